"""The calibration of the library mapping on Authume P1 by distribution, with a held-out half
(``authume-report --calibrate --holdout``; on Celery ``scripts/calibrate_authume.py --celery
--holdout``; docs/adr/0016).

- **Objective** (:data:`OBJECTIVES`): the CRPS (m) of each block's simulated runouts against
  its measured runout, averaged over the blocks (``crps_m``, the default: it rewards the
  right median AND the right spread per block, and is smooth in the parameters), or the KS
  distance of all runouts (``ks``), or three calibrated targets at once (``targets``: KS,
  the median and the spread, each over its tolerance), or epsilon of Eq. 4.21 on the runout
  curve (``epsilon``, the thesis's; kept for comparison). Every set is scored on the same
  events (releases 0..repetitions-1 of one seed).
- **Parameters** (:data:`CALIBRATION_RANGES`): Material fields per substrate class
  (``field@code``) or for every material (``field``), and scalar SimulationParams fields.
  The list is a plain dict: a new law's parameter (a per-block latent-factor sigma, a ground
  roughness scale) is calibrated by adding its name and range here, or per run with
  ``--range NAME=LOW:HIGH``; Material fields go into the calibrated mapping's overrides,
  SimulationParams scalars next to it (``calibrated_params`` of the report).
- **Held-out split** (:func:`holdout_split`, :data:`SPLITS`): ``mass`` (the default) sorts
  the blocks by mass (ties by their CSV order) and deals them alternately to the calibration
  half (ranks 0, 2, 4, ...: 21 blocks of P1) and to the held-out half (ranks 1, 3, ...: 20
  blocks); both halves span the masses alike. ``zone`` sorts them by the field zone of their
  stop (slope, bench, floor), then by mass: both halves then hold the field's zone shares,
  which fixes the held-out bench / floor share (and so, on P1, its median) to the fitted
  half's: such a check tests the positions within each zone, KS and the lateral scatter,
  not the share. ``fold=1`` swaps the halves. The calibration sees only its half's blocks
  (their volumes are the scene's releases, their stops the target); the held-out half is
  then simulated with the calibrated set and judged against the UNCALIBRATED targets
  (:func:`holdout_report`): ``held_out_validation``. Each such verdict carries how far apart
  the two halves are (:func:`simulator.authume_metrics.exact_fit_rate`): P1's mass halves
  put 8 and 12 of the 20 bench stops apart, and a calibration reproducing its half exactly
  would pass the other half 0 % of the time (docs/adr/0016, decision 8).
- **Cross-validation** (:func:`run_cross_validation`, ``--cross``): both folds calibrated
  and each judged on the other half (the validation: both folds' held-out verdicts); the
  pool of the two held-out halves gives out-of-sample CRPS and PIT per block.
- **In-sample fit**: the calibrated set run on all the blocks (``report_calibrated.*``)
  includes the blocks it was fitted on (all of them without ``--holdout``, the calibration
  half with it): its verdicts, against the calibrated targets and the uncalibrated ones, are
  labelled ``in_sample_fit`` (an in-sample fit is biased towards passing; it is not a
  validation). Without ``--holdout`` there is no validation verdict.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from simulator import authume as A
from simulator import authume_metrics as M
from simulator import calibration as cal
from simulator.errors import ParameterError

__all__ = ["CALIBRATION_RANGES", "OBJECTIVES", "DEFAULT_SEARCH", "SPLITS", "holdout_split",
           "parse_range", "calibrate_p1", "split_calibrated", "holdout_report",
           "shape_ranges"]

#: The searched parameters and their ranges (units of the fields: kna dimensionless,
#: rolling_friction = tan(phi_r), rolling_roughness m, slope_var rad). The library's values
#: (authume.yaml): class 1 soil 2 (mu_r 0.2, roughness 0.009 m), class 2 soil 5 (kna 21.7,
#: mu_r 0.2, slope_var 0.15). rolling_friction@1 above ~0.6 (tan 30 deg, the slope) stops
#: every block on the slope: the range ends there. The laws of ADR 0015: the per-block
#: latent factor's log-sd ``block_sigma`` (default 0.2; 0.6 is three times the literature's
#: upper value), the lateral deviation after a rebound on hard ground ``deviation@2`` (rad,
#: default 0.2) and its obstacle height of the 20 % quantile ``rg20@2`` (m). The tangential
#: law of docs/adr/0019: E_t0.5 per class (``et05@1``, ``et05@2``, m^3/s^2 at R_ref = 1 m;
#: the library keeps the Foj calibration's 22.6 on every class, where hard ground should keep
#: more of its tangential speed than soil) and the size exponent ``kt_size_exponent`` on
#: every material (1: the thesis's E_d = R v_N^2; 0: scale-free). The off-centre impacts of
#: docs/adr/0020: ``eccentricity@1``, ``eccentricity@2`` (the lever arm over R, -).
CALIBRATION_RANGES = {
    "rolling_friction@1": [0.0, 0.65],
    "rolling_roughness@1": [0.0, 0.15],
    "slope_var@1": [0.05, 0.6],
    "kna@2": [12.0, 30.0],
    "rolling_friction@2": [0.0, 0.4],
    "slope_var@2": [0.05, 0.4],
    "block_sigma": [0.0, 0.6],
    "deviation@2": [0.0, 0.5],
    "rg20@2": [0.0, 0.4],
    "et05@1": [5.0, 400.0],
    "et05@2": [10.0, 1000.0],
    "kt_size_exponent": [0.0, 1.0],
    "eccentricity@1": [0.0, 1.0],
    "eccentricity@2": [0.0, 1.5],
}


def shape_ranges(ranges: dict) -> dict:
    """``ranges`` for blocks that carry their own lever scales (docs/adr/0021): each
    ``eccentricity@code`` (which such blocks ignore) becomes ``lever_share@code`` in [0, 1]
    (the share of a block's own lever its impacts on that ground meet); the rest unchanged."""
    out = {}
    for k, v in ranges.items():
        name, sep, code = k.partition(cal.CLASS_SEPARATOR)
        if name == "eccentricity":
            out[f"lever_share{sep}{code}"] = [0.0, 1.0]
        else:
            out[k] = v
    return out


_OFF = {k: 0.0 for k in cal.CRITERIA}
#: The objectives: criterion weights of :func:`simulator.calibration.score`. ``targets``:
#: three of the calibrated targets (:data:`simulator.authume_metrics.CALIBRATED_TARGETS`),
#: each error over its tolerance, summed: KS / 0.15 + |p50 error| / 0.10 + |ln spread
#: ratio| / ln 1.25 (the tighter side of [0.8, 1.25]; a set meeting all three has every
#: term below 1). It is target fitting, said plainly: its in-sample verdicts are its
#: training loss, not evidence. It searches for what
#: the targets ask of the calibration half; the held-out half is the check that it did not
#: fit that half's noise (docs/adr/0016, decision 8).
OBJECTIVES = {"crps_m": {**_OFF, "crps_m": 1.0}, "ks": {**_OFF, "ks": 1.0},
              "epsilon": {**_OFF, "runout": 1.0},
              "targets": {**_OFF, "ks": 1.0 / M.CALIBRATED_TARGETS["ks"],
                          "p50_rel": 1.0 / M.CALIBRATED_TARGETS["p50"],
                          "spread_log": 1.0 / float(min(
                              -np.log(M.CALIBRATED_TARGETS["spread"][0]),
                              np.log(M.CALIBRATED_TARGETS["spread"][1])))}}
#: The default search (SearchSettings fields).
DEFAULT_SEARCH = dict(n_lhs=32, refine_batches=20, population=12, initial_step=0.25,
                      min_step=0.005, sensitivity_points=0, seed=0)

#: runner(scene_dict, target, ranges, settings, weights, repetitions, eval_seed) ->
#: (outcome as simulator.calibration.calibrate's, how it ran)
Runner = Callable[..., tuple]


#: The held-out splits of :func:`holdout_split`.
SPLITS = ("mass", "zone")


def holdout_split(data: A.AuthumeData, split: str = "mass",
                  fold: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(calibration, held-out) block indices (see the module): the blocks sorted by mass
    (``split="mass"``) or by field zone then mass (``"zone"``), dealt alternately; ``fold``
    1 swaps the two halves."""
    if split not in SPLITS:
        raise ParameterError(f"split must be one of {SPLITS}, got {split!r}")
    if fold not in (0, 1):
        raise ParameterError(f"fold must be 0 or 1, got {fold!r}")
    if split == "mass":
        order = np.argsort(data.mass_kg, kind="stable")
    else:
        labels = M.field_zone_labels(data, M.field_summary(data))
        rank = np.array([M.zones.ZONES.index(z) if z in M.zones.ZONES else len(M.zones.ZONES)
                         for z in labels])
        order = np.lexsort((np.arange(data.n_blocks), data.mass_kg, rank))
    halves = np.sort(order[0::2]), np.sort(order[1::2])
    return halves if fold == 0 else halves[::-1]


def parse_range(text: str) -> tuple[str, list[float]]:
    """``NAME=LOW:HIGH`` -> (NAME, [LOW, HIGH])."""
    name, sep, rest = str(text).partition("=")
    lo, sep2, hi = rest.partition(":")
    try:
        if not (sep and sep2 and name):
            raise ValueError
        return name.strip(), [float(lo), float(hi)]
    except ValueError:
        raise ParameterError(f"a range is NAME=LOW:HIGH, got {text!r}") from None


def _in_process(scene_dict, target, ranges, settings, weights, repetitions, eval_seed):
    from simulator.scene import scene_from_dict

    evaluate = cal.scene_evaluator(scene_from_dict(scene_dict), target,
                                   repetitions=repetitions, seed=eval_seed, weights=weights)
    return cal.calibrate(evaluate, ranges, settings), "one process"


def calibrate_p1(data: A.AuthumeData, folder, *, holdout: bool = True, ranges=None,
                 search: dict | None = None, repetitions: int = 60, eval_seed: int = 2,
                 objective: str = "crps_m", mapping=None, density: float = A.DENSITY,
                 runner: Runner | None = None, shape: bool = False,
                 rest_stop: bool = False, split: str = "mass", fold: int = 0) -> dict:
    """Calibrate ``ranges`` (default :data:`CALIBRATION_RANGES`; with ``shape``, through
    :func:`shape_ranges`) on P1's blocks (with ``holdout``, on the calibration half only)
    against ``objective``; ``shape`` and ``rest_stop``: the options of docs/adr/0021
    (:func:`simulator.authume.calibration_scene`); ``split`` and ``fold``: the halves of
    :func:`holdout_split`.

    ``folder``: where the DEM and zones rasters are (the scene names them by path);
    ``search``: SearchSettings fields over :data:`DEFAULT_SEARCH`; ``runner``: how the
    evaluations run (default: in this process; ``scripts/calibrate_authume.py`` passes the
    Celery one). Returns {best_parameters, best_errors, library_errors, n_evaluations,
    wall_time_s, history, blocks, held_out, split, objective, ranges, search, how}.
    """
    if objective not in OBJECTIVES:
        raise ParameterError(f"objective must be one of {sorted(OBJECTIVES)}, got "
                             f"{objective!r}")
    if repetitions < 1:
        raise ParameterError(f"repetitions must be >= 1, got {repetitions}")
    if ranges is None:
        ranges = shape_ranges(CALIBRATION_RANGES) if shape else CALIBRATION_RANGES
    ranges = dict(ranges)
    settings = cal.SearchSettings.from_json({**DEFAULT_SEARCH, **(search or {})})
    cal.ParameterSpace(ranges)  # a bad name or range fails before anything runs
    blocks, held = (holdout_split(data, split, fold) if holdout
                    else (np.arange(data.n_blocks), np.array([], dtype=np.int64)))
    sub = data.subset(blocks)
    folder = Path(folder)
    scene = A.calibration_scene(sub, folder / A.DATA_FILES[0], folder / A.DATA_FILES[1],
                                mapping=mapping, density=density, shape=shape,
                                rest_stop=rest_stop)
    target = A.calibration_target(sub, density)
    weights = OBJECTIVES[objective]
    from simulator.scene import scene_from_dict

    library = cal.scene_evaluator(scene_from_dict(json.loads(json.dumps(scene))), target,
                                  repetitions=repetitions, seed=eval_seed, weights=weights)({})
    out, how = (runner or _in_process)(scene, target, ranges, settings, weights, repetitions,
                                       eval_seed)
    return dict(best_parameters=out["best_parameters"], best_errors=out["best_epsilons"],
                library_errors=library, n_evaluations=out["n_evaluations"],
                wall_time_s=out["wall_time_s"], history=out["history"],
                blocks=blocks.tolist(), held_out=held.tolist(), objective=objective,
                split=dict(by=split, fold=int(fold)) if holdout else None,
                ranges=ranges, search=dataclasses.asdict(settings), how=how,
                repetitions=repetitions, eval_seed=eval_seed,
                options=dict(shape=bool(shape), rest_stop=bool(rest_stop)))


def split_calibrated(best: dict, mapping=None) -> tuple[dict, dict]:
    """(land-cover mapping with the Material fields as overrides, the scalar SimulationParams
    fields) of a calibrated set."""
    params = {k: v for k, v in best.items() if k in cal.PARAM_FIELDS}
    rest = {k: v for k, v in best.items() if k not in params}
    return A.calibrated_mapping(rest, mapping), params


def holdout_report(data: A.AuthumeData, held_out, calibrated_map, calibrated_params=None, *,
                   events: int = 40, seed: int = 1, mapping=None, out=None,
                   figures: bool = True, shape: bool = False, rest_stop: bool = False) -> dict:
    """The held-out blocks simulated with the library and the calibrated set: the report of
    :func:`simulator.authume.authume_report` on them (files ``*_holdout``), whose
    ``held_out_validation`` of the ``calibrated`` run is the validation verdict (the
    uncalibrated targets, judged on blocks the calibration never saw)."""
    held_out = np.asarray(held_out, dtype=np.int64)
    if held_out.size < 2:
        raise ParameterError("a held-out check needs at least two held-out blocks")
    return A.authume_report(data.subset(held_out), events=events, seed=seed, mapping=mapping,
                            calibrated=calibrated_map, calibrated_params=calibrated_params,
                            calibrated_on=0, out=out, figures=figures, stem="_holdout",
                            shape=shape, rest_stop=rest_stop,
                            title=f"Authume P1 held-out half ({held_out.size} blocks)")


def run_calibration(data, folder, out_dir, *, holdout: bool, events: int, seed: int,
                    figures: bool = True, **kw) -> dict:
    """The whole ``--calibrate`` command: calibrate, write ``calibrated_mapping.yaml``, report
    all P1 blocks with it (``report_calibrated.*``: an in-sample fit, ``in_sample_fit``)
    and, with ``holdout``, the held-out half (``report_holdout.*``: the validation,
    ``held_out_validation``); ``calibration.json`` sums up (keys ``in_sample_fit`` and
    ``held_out_validation``, None without ``holdout``)."""
    import yaml

    t0 = time.perf_counter()
    c = calibrate_p1(data, folder, holdout=holdout, **kw)
    mapping, params = split_calibrated(c["best_parameters"], kw.get("mapping"))
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / "calibrated_mapping.yaml"
    path.write_text("# Authume P1 calibrated by distribution (docs/adr/0016): the library\n"
                    "# mapping with the calibrated values as overrides\n"
                    + yaml.safe_dump(mapping, sort_keys=False))
    opts = dict(shape=bool(kw.get("shape", False)), rest_stop=bool(kw.get("rest_stop", False)))
    full = A.authume_report(data, events=events, seed=seed, mapping=kw.get("mapping"),
                            calibrated=path, calibrated_params=params,
                            calibrated_on=len(c["blocks"]), out=out_dir, figures=figures,
                            **opts)
    held = None
    if holdout:
        held = holdout_report(data, c["held_out"], path, params, events=events, seed=seed,
                              mapping=kw.get("mapping"), out=out_dir, figures=figures, **opts)
    summary = {k: v for k, v in c.items() if k != "history"}
    summary.update(mapping=str(path), calibrated_params=params, check_events=events,
                   check_seed=seed, seconds=time.perf_counter() - t0,
                   in_sample_fit=dict(full["runs"]["calibrated"]["in_sample_fit"],
                                      perfect_model=full["perfect_model"],
                                      calibrated=full["runs"]["calibrated"]),
                   held_out_validation=None if held is None else dict(
                       blocks=held["blocks"], field=held["field"],
                       perfect_model=held["perfect_model"], library=held["runs"]["library"],
                       calibrated=held["runs"]["calibrated"],
                       verdict=held["runs"]["calibrated"]["held_out_validation"][
                           "uncalibrated_targets"],
                       exact_fit=M.exact_fit_rate(data.stops, data.release_point,
                                                  c["blocks"], c["held_out"],
                                                  m=events * len(c["held_out"]))))
    (out_dir / "calibration.json").write_text(json.dumps(summary, indent=2, default=float))
    return dict(summary=summary, full=full, holdout=held)


def _cross_fold(data, folder, out_dir: Path, fold: int, *, split, events, seed, base, lib,
                opts, kw) -> tuple[dict, tuple]:
    """One fold of :func:`run_cross_validation`: calibrate on its half, write its mapping,
    judge the other half with that set (seed ``seed + fold``), one run for the verdict and
    the pool: the calibrated run :func:`holdout_report` would make. Returns (the fold's
    entry, (held-out indices, :func:`simulator.authume._run` of them) for the pool)."""
    import yaml

    from simulator import materials

    c = calibrate_p1(data, folder, holdout=True, split=split, fold=fold, **kw)
    mapping, params = split_calibrated(c["best_parameters"], kw.get("mapping"))
    path = out_dir / f"calibrated_mapping_fold{fold}.yaml"
    path.write_text(yaml.safe_dump(mapping, sort_keys=False))
    held = np.asarray(c["held_out"], dtype=np.int64)
    sub = data.subset(held)
    p, terrain, _ = A._report_runs(sub, base, lib, materials.load_mapping(mapping),
                                   params)["calibrated"]
    field = M.field_summary(sub)           # the held-out half's own stops, as holdout_report
    raw = A._run(sub, p, terrain, events=events, seed=seed + fold, density=base.density,
                 shape=opts["shape"], field=field)
    run = raw["metrics"]
    entry = dict(
        fold=fold, blocks=c["blocks"], held_out=c["held_out"],
        best_parameters=c["best_parameters"], best_errors=c["best_errors"],
        n_evaluations=c["n_evaluations"], wall_time_s=c["wall_time_s"],
        objective=c["objective"], mapping=str(path), calibrated_params=params,
        held_out_validation=dict(
            verdict=M.verdicts(run),
            perfect_model=A._perfect_model(sub, field, events)["uncalibrated"],
            metrics={k: run[k] for k in ("p50_error", "spread_ratio", "ks", "ks_critical",
                                          "lateral_ratio", "crps_m")},
            exact_fit=M.exact_fit_rate(data.stops, data.release_point, c["blocks"],
                                       c["held_out"], m=events * len(c["held_out"]))))
    return entry, (held, raw)


def run_cross_validation(data: A.AuthumeData, folder, out_dir, *, split: str = "mass",
                         events: int = 40, seed: int = 1, **kw) -> dict:
    """Two-fold cross-validation (``authume-report --calibrate --cross``): calibrate on each
    half of :func:`holdout_split` (``split``, folds 0 and 1; ``kw`` as
    :func:`calibrate_p1`'s) and judge the OTHER half with that set.

    - **The validation** is each fold's held-out verdict (:func:`holdout_report`: the
      uncalibrated targets against that half's own stops, next to a perfect model's rates
      at that size and the split's :func:`simulator.authume_metrics.exact_fit_rate`); fold
      ``f`` simulates its held-out half with seed ``seed + f`` (independent streams).
    - **The pool** (:func:`simulator.authume.pooled_run`, run
      :data:`simulator.authume.CROSS_VALIDATED`): both held-out halves together, every block
      once, with the set calibrated on the other half. Its CRPS and PIT per block are out of
      sample (each block's ensemble against its own measured stop); its distribution
      verdicts are not (each half's stops were fitted by one of the two sets, and a set
      that copies its half passes them), and are labelled so.

    Writes ``cross_validation.json``, ``report_cross.txt`` and each fold's mapping
    ``calibrated_mapping_fold{0,1}.yaml``. Returns {report (runs ``library`` and the pool),
    folds: [{fold, blocks, held_out, best_parameters, best_errors, n_evaluations,
    wall_time_s, objective, mapping, calibrated_params, held_out_validation: {verdict,
    perfect_model, metrics, exact_fit}}], validation: {folds_passed, both, perfect_both},
    split, seconds}."""
    from simulator import materials
    from simulator.params import SimulationParams

    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    density = kw.get("density", A.DENSITY)
    opts = dict(shape=bool(kw.get("shape", False)), rest_stop=bool(kw.get("rest_stop", False)))
    base = SimulationParams(density=density, rest_stop=opts["rest_stop"])
    mapping_src = kw.get("mapping") or A.DEFAULT_MAPPING
    lib = materials.load_mapping(mapping_src)
    field = M.field_summary(data)
    folds, parts = [], []
    for fold in (0, 1):
        f, part = _cross_fold(data, folder, out_dir, fold, split=split, events=events,
                              seed=seed, base=base, lib=lib, opts=opts, kw=kw)
        folds.append(f)
        parts.append(part)
    report = A._report_head(data, field, events=events, seed=seed, density=density,
                            mapping_src=mapping_src, title=f"Authume P1, two-fold "
                            f"cross-validation (split by {split})", options=opts)
    library = A._run(data, lib.apply(base), lib.split_terrain(data.terrain), events=events,
                     seed=seed, density=density, field=field, shape=opts["shape"])
    pooled = A.pooled_run(data, parts, field)
    report["runs"] = {
        "library": A._run_entry(library, A._mapping_labels(lib), "library", data.n_blocks, None),
        A.CROSS_VALIDATED: A._run_entry(pooled, {"fold 0 and fold 1": "calibrated mappings"},
                                        A.CROSS_VALIDATED, data.n_blocks, None)}
    passed = [all(f["held_out_validation"]["verdict"].values()) for f in folds]
    result = dict(report=report, folds=folds, split=split, seconds=time.perf_counter() - t0,
                  validation=dict(folds_passed=int(sum(passed)), both=all(passed),
                                  perfect_both=float(np.prod(
                                      [f["held_out_validation"]["perfect_model"]["all"]
                                       for f in folds]))))
    (out_dir / "cross_validation.json").write_text(json.dumps(result, indent=2, default=float))
    (out_dir / "report_cross.txt").write_text(format_cross_validation(result))
    return result


def format_cross_validation(result: dict) -> str:
    """The printed outcome of :func:`run_cross_validation`."""
    lines = []
    for f in result["folds"]:
        key = f["objective"] if f["objective"] in f["best_errors"] else "objective"
        lines.append(f"fold {f['fold']}: calibrated on {len(f['blocks'])} blocks "
                     f"({f['objective']} {f['best_errors'][key]:.4f}, {f['n_evaluations']} "
                     f"evaluations, {f['wall_time_s']:.1f} s), judged on the other "
                     f"{len(f['held_out'])}")
    runs = result["report"]["runs"]
    lines += ["", A.format_report(result["report"]), "",
              f"per-block CRPS out of sample {runs[A.CROSS_VALIDATED]['crps_m']:.2f} m "
              f"(the library, uncalibrated: {runs['library']['crps_m']:.2f} m)"]
    for f in result["folds"]:
        h = f["held_out_validation"]
        m = h["metrics"]
        lines += [f"VALIDATION fold {f['fold']} ({len(f['held_out'])} blocks not calibrated on; "
                  f"the uncalibrated targets): median {100 * m['p50_error']:+.1f} %, spread "
                  f"{m['spread_ratio']:.2f}, KS {m['ks']:.3f} vs {m['ks_critical']:.3f}, "
                  f"lateral {m['lateral_ratio']:.2f}: "
                  + A.verdict_text(h["verdict"], h["perfect_model"]),
                  exact_fit_text(h["exact_fit"], dict(by=result["split"], fold=f["fold"]),
                                 cross=True)]
    v = result["validation"]
    lines.append(f"VALIDATION, both folds: {v['folds_passed']} of 2 pass"
                 f" (a perfect model passes both about {100 * v['perfect_both']:.0f} % of the "
                 f"time) ({result['seconds']:.0f} s)")
    return "\n".join(lines)


def exact_fit_text(rate: dict, split: dict, cross: bool = False) -> str:
    """The line that reads a held-out verdict against how far apart its split's halves are
    (:func:`simulator.authume_metrics.exact_fit_rate`); ``cross``: a fold of
    :func:`run_cross_validation` (no pointer to it)."""
    rates = ", ".join(f"{k} {100 * rate[k]:.0f} %" for k in ("p50", "spread", "ks", "lateral"))
    far = ""
    if rate["all"] < 0.5:
        far = (" The halves differ by more than the targets allow"
               + ("." if cross else ": read this verdict with the two-fold cross-validation "
                                    "(--cross)."))
    return (f"  split by {split['by']}, fold {split['fold']}: a calibration that reproduced its "
            f"{rate['fitted']} blocks exactly would pass these {rate['held']} "
            f"{100 * rate['all']:.0f} % of the time ({rates}).{far}")


def format_calibration(result: dict) -> str:
    """The printed outcome of :func:`run_calibration`."""
    s = result["summary"]
    obj = s["objective"]
    key = obj if obj in s["best_errors"] else "objective"     # "targets": a weighted sum
    lines = [
        f"Authume P1 calibration ({s['how']}): objective {obj} on {len(s['blocks'])} blocks"
        f"{' (the calibration half)' if s['held_out'] else ''} x {s['repetitions']} events "
        f"of seed {s['eval_seed']}; {s['n_evaluations']} evaluations, "
        f"{s['wall_time_s']:.1f} s",
        f"  {obj}: library {s['library_errors'][key]:.4f} -> calibrated "
        f"{s['best_errors'][key]:.4f}",
    ]
    for k in sorted(s["best_parameters"]):
        lo, hi = s["ranges"][k]
        lines.append(f"  {k:<24}{s['best_parameters'][k]:>10.4g}   [{lo:g}, {hi:g}]")
    lines += ["", A.format_report(result["full"])]
    fit = result["full"]["runs"]["calibrated"]["in_sample_fit"]
    lines += ["", f"IN-SAMPLE FIT (all {fit['blocks']} blocks, {fit['fitted_blocks']} of them "
                  f"calibrated on; not a validation): calibrated targets "
              + A.verdict_text(fit["calibrated_targets"],
                               result["full"]["perfect_model"]["calibrated"])]
    if result["holdout"] is None:
        lines.append("NO VALIDATION: every block was calibrated on (run with --holdout for a "
                     "held-out verdict)")
    else:
        held = result["holdout"]
        ok = held["runs"]["calibrated"]["held_out_validation"]["uncalibrated_targets"]
        lines += ["", A.format_report(held), "",
                  f"VALIDATION (held-out half, {held['blocks']} blocks not calibrated on; the "
                  f"uncalibrated targets): "
                  + A.verdict_text(ok, held["perfect_model"]["uncalibrated"]),
                  exact_fit_text(s["held_out_validation"]["exact_fit"], s["split"])]
    lines.append(f"\nwrote {s['mapping']}, calibration.json")
    return "\n".join(lines)
