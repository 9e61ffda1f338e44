"""Can any set of today's laws meet the calibrated targets on Authume P1? A feasibility probe.

A calibration (:mod:`simulator.authume_calibration`) follows one noisy path through 14
parameters and returns its best set: when that set fails a target, it does not say whether
the laws cannot meet it or the search missed it. The probe asks the first question directly:

- ``sets`` parameter sets spread over the calibration box (``ranges``, default
  :data:`simulator.authume_calibration.CALIBRATION_RANGES`) by a Latin hypercube
  (:func:`simulator.calibration.latin_hypercube`, seed ``probe_seed``), each run on ALL the
  blocks (``events`` drops of each, seed ``seed``) and judged exactly as the report judges a
  calibrated run (:func:`simulator.authume_metrics.calibrated_verdicts`: median within
  +-10 %, spread ratio in [0.8, 1.25], KS <= 0.15, every zone share inside the field's
  interval), and by the uncalibrated targets too.
- **What it can say.** Every set is judged on ONE evaluation (the same ``seed`` for all: the
  streams are keyed by seed and block, so a set's verdict is a fixed function of its
  parameters). If k of the N sets pass, the share of the box (its volume, under the uniform
  measure of the hypercube) where such an evaluation passes is below the one-sided exact
  95 % Clopper-Pearson bound B (:func:`share_upper_bound`; 1 - 0.05^(1/N), about 3 / N, when
  k = 0). Exact for independent uniform points; a Latin hypercube's count varies no more than
  N / (N - 1) times an independent sample's (Owen 1997), so B holds to that factor. A region
  where a set passes with probability at least c per evaluation has a volume of at most
  about B / c (c = 0.55, a perfect model's rate on P1, doubles B). A region smaller than
  that can be missed, the ranges bound the search and are linear (a range over decades
  puts few sets in its lowest decade): a statement about the box, not a proof.
- **Selection.** The best of N noisy evaluations is biased towards passing (a winner's
  curse: the same set on other events scores worse). Every passing set and the ``confirm``
  best ones by the targets score (:data:`simulator.authume_calibration.OBJECTIVES`
  ``targets``) are run again with seed ``seed + 1`` (independent events): a pass that does
  not come back is sampling noise.
- **The size effect.** Each set's size dependence too: the simulated events' Spearman rho
  of runout on block mass against the field's
  (:func:`simulator.calibration.distribution.size_dependence`), how many sets reproduce it,
  and the largest rho the box reaches.
- **Where the bench stops lie.** Each set's median bench-stop runout against the field's
  (:func:`bench_p50`): on P1 the sets that make the median put them too near the wall.
- **The front.** The lowest KS among the sets meeting the median, spread and zone targets,
  and the lowest median error among those meeting KS, spread and zones: how far the laws are
  from the targets where they come closest.

An in-sample statement (the sets are judged on the stops they are chosen by) and a search
over the box, not a validation: the validation stays the cross-validation of
:func:`simulator.authume_calibration.run_cross_validation`.
"""

from __future__ import annotations

import json
import math
import time
from pathlib import Path

import numpy as np

from simulator import authume as A
from simulator import authume_metrics as M
from simulator import authume_zones as Z
from simulator import calibration as cal
from simulator.calibration.distribution import binomial_cdf
from simulator.errors import ParameterError

__all__ = ["feasibility_probe", "format_feasibility", "share_upper_bound", "write_feasibility",
           "bench_p50"]

#: Most sets a probe takes (each is a full run of every block: 200,000 sets are about 2.5 h
#: of one core on P1, and the result keeps every set).
MAX_SETS = 200_000
#: The metrics kept per set (:func:`simulator.authume_metrics.run_metrics`' names).
KEPT = ("p50_error", "spread_ratio", "ks", "ks_critical", "crps_m", "lateral_ratio")


def share_upper_bound(k: int, n: int, conf: float = 0.95) -> float:
    """One-sided exact (Clopper-Pearson) upper confidence bound of a share from k successes
    in n trials: the p with P(Bin(n, p) <= k) = 1 - ``conf`` (1 when k = n; 1 - 0.05^(1/n)
    when k = 0 at 95 %, about 3 / n)."""
    if n < 1 or not 0 <= k <= n:
        raise ParameterError(f"a share bound needs 0 <= k <= n, n >= 1; got {k}, {n}")
    if not 0.0 < conf < 1.0:
        raise ParameterError(f"conf must be in (0, 1), got {conf}")
    if k == n:
        return 1.0
    lo, hi = k / n, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if binomial_cdf(k, n, mid) > 1.0 - conf:
            lo = mid
        else:
            hi = mid
    return float(hi)


def _targets_score(metrics: dict) -> float:
    """The ``targets`` objective of :mod:`simulator.authume_calibration` on a run's metrics:
    KS / 0.15 + |p50 error| / 0.10 + |ln spread ratio| / ln 1.25 (every term below 1 when
    the three targets are met; inf when the simulated spread is 0)."""
    from simulator.authume_calibration import OBJECTIVES

    w = OBJECTIVES["targets"]
    ratio = metrics["spread_ratio"]
    spread_log = abs(math.log(ratio)) if ratio > 0 else math.inf
    return float(w["ks"] * metrics["ks"] + w["p50_rel"] * abs(metrics["p50_error"])
                 + w["spread_log"] * spread_log)


def _judge(run: dict) -> dict:
    """One set's entry from its :func:`simulator.authume._run`: the kept metrics, the size
    dependence (the simulated events' median Spearman rho of runout on mass, whether the
    field's rho lies in their 95 % range, the field's rho), the zone shares, both sets of
    verdicts and the targets score."""
    m = run["metrics"]
    calibrated = M.calibrated_verdicts(m)
    score = _targets_score(m)
    size = m["size_dependence"]
    return dict({k: float(m[k]) for k in KEPT},
                size_rho=None if size is None else size["simulated"]["median"],
                size_consistent=None if size is None else size["inside"],
                size_field_rho=None if size is None else size["field"],
                zones={z: float(v["share"]) for z, v in m["zones"].items()},
                calibrated=calibrated, passed=all(calibrated.values()),
                uncalibrated=M.verdicts(m), score=score if math.isfinite(score) else None)


def bench_p50(terrain, x, y, runout, levels) -> float | None:
    """Median runout (m) of the stops at ``x``, ``y`` (m) that ``terrain``'s heights put on
    the bench (:func:`simulator.authume_zones.classify_zones` with the zone ``levels``, m);
    None when none is there. Where a set places its bench stops: on P1 every set with the
    field's median puts them nearer the wall than the field's (docs/adr/0016, decision 9)."""
    on = Z.classify_zones(terrain, x, y, levels) == "bench"
    return float(np.median(np.asarray(runout)[on])) if np.any(on) else None


def _rank(e: dict) -> float:
    """Sort key of a set by its targets score (None, a zero spread, last)."""
    return math.inf if e["score"] is None else e["score"]


class _Runner:
    """Runs parameter sets on every block: the mapping's materials with the set applied
    (:func:`simulator.calibration.apply_parameters`, as the calibration's evaluations do) on
    the mapping's split terrain."""

    def __init__(self, data, *, mapping, density, shape, rest_stop, events):
        from simulator import materials
        from simulator.params import SimulationParams

        self.data, self.events, self.shape = data, events, shape
        lib = materials.load_mapping(A.DEFAULT_MAPPING if mapping is None else mapping)
        self.base = lib.apply(SimulationParams(density=density, rest_stop=rest_stop))
        self.terrain = lib.split_terrain(data.terrain)
        self.field = M.field_summary(data)
        self.field_bench_p50 = bench_p50(data.terrain, data.stops[:, 0], data.stops[:, 1],
                                         data.field_runout, self.field["zone_levels"])

    def __call__(self, values: dict, seed: int) -> dict:
        params = cal.apply_parameters(self.base, values)
        run = A._run(self.data, params, self.terrain, events=self.events, seed=seed,
                     density=params.density, field=self.field, shape=self.shape)
        return dict(_judge(run), bench_p50=bench_p50(self.data.terrain, run["x"], run["y"],
                                                     run["runout"],
                                                     self.field["zone_levels"]))


def _check(sets: int, events: int, confirm: int) -> None:
    if not 1 <= sets <= MAX_SETS:
        raise ParameterError(f"sets must be >= 1 and <= {MAX_SETS:,}, got {sets}")
    if events < 1:
        raise ParameterError(f"events must be >= 1, got {events}")
    if confirm < 0:
        raise ParameterError(f"confirm must be >= 0, got {confirm}")


def _front(entries: list[dict]) -> dict:
    """The closest approach to the calibrated targets: the lowest KS where the median,
    spread and zones pass, the lowest |median error| where KS, spread and zones pass (None
    where no set meets the other three)."""
    def best(key, others):
        ok = [e for e in entries if all(e["calibrated"][o] for o in others)]
        return None if not ok else min(ok, key=key)

    ks = best(lambda e: e["ks"], ("p50", "spread", "zones"))
    p50 = best(lambda e: abs(e["p50_error"]), ("ks", "spread", "zones"))
    return dict(lowest_ks_where_others_pass=None if ks is None else ks["ks"],
                lowest_p50_error_where_others_pass=None if p50 is None else p50["p50_error"],
                lowest_ks_set=ks, lowest_p50_set=p50)


def feasibility_probe(data: A.AuthumeData, *, sets: int = 500, events: int = 40, seed: int = 1,
                      probe_seed: int = 0, ranges: dict | None = None, mapping=None,
                      density: float = A.DENSITY, shape: bool = False,
                      rest_stop: bool = False, confirm: int = 5, progress=None) -> dict:
    """Run ``sets`` Latin-hypercube parameter sets of ``ranges`` on all of ``data``'s blocks and
    judge each against the calibrated targets (module docstring).

    ``mapping``: the land-cover mapping the sets modify (default
    :data:`simulator.authume.DEFAULT_MAPPING`); ``shape``, ``rest_stop``: the options of
    docs/adr/0021; ``confirm``: how many of the best sets by the targets score are run again
    on seed ``seed + 1`` (every passing set is); ``progress``: called with (done, total).

    Returns {sets: [{parameters, p50_error, spread_ratio, ks, ks_critical, crps_m,
    lateral_ratio, size_rho, size_consistent, size_field_rho, zones, calibrated, passed,
    uncalibrated, score, bench_p50 (m, :func:`bench_p50`)}], library (the same entry for the
    unmodified mapping), field_bench_p50 (m), passes:
    {p50, spread, ks, zones, all, size_consistent}, share_bound (95 %
    upper bound of the passing share of the box), front, confirmed: [{index, first, again}],
    settings, seconds}.
    """
    _check(sets, events, confirm)
    if ranges is None:
        from simulator.authume_calibration import CALIBRATION_RANGES, shape_ranges

        ranges = shape_ranges(CALIBRATION_RANGES) if shape else CALIBRATION_RANGES
    space = cal.ParameterSpace(dict(ranges))       # a bad name or range fails here
    t0 = time.perf_counter()
    run = _Runner(data, mapping=mapping, density=density, shape=shape, rest_stop=rest_stop,
                  events=events)
    library = run({}, seed)
    entries = []
    for i, unit in enumerate(cal.latin_hypercube(sets, space.dim, probe_seed)):
        values = space.values(unit)
        entries.append(dict(parameters=values, **run(values, seed)))
        if progress is not None:
            progress(i + 1, sets)
    passes = {t: int(sum(e["calibrated"][t] for e in entries))
              for t in ("p50", "spread", "ks", "zones")}
    passes["all"] = int(sum(e["passed"] for e in entries))
    passes["size_consistent"] = int(sum(bool(e["size_consistent"]) for e in entries))
    ranked = sorted(range(sets), key=lambda i: _rank(entries[i]))
    again = sorted({i for i in range(sets) if entries[i]["passed"]} | set(ranked[:confirm]),
                   key=lambda i: _rank(entries[i]))
    confirmed = [dict(index=i, first=entries[i], again=run(entries[i]["parameters"], seed + 1))
                 for i in again]
    return dict(sets=entries, library=library, passes=passes,
                field_bench_p50=run.field_bench_p50,
                share_bound=share_upper_bound(passes["all"], sets), front=_front(entries),
                confirmed=confirmed, seconds=time.perf_counter() - t0,
                settings=dict(sets=sets, events=events, seed=seed, probe_seed=probe_seed,
                              ranges={k: list(map(float, v)) for k, v in ranges.items()},
                              mapping=str(A.DEFAULT_MAPPING if mapping is None else mapping)
                              if not isinstance(mapping, dict) else "(a mapping given inline)",
                              shape=bool(shape), rest_stop=bool(rest_stop), confirm=confirm,
                              blocks=data.n_blocks))


def _line(e: dict) -> str:
    z = e["zones"]
    failed = [k for k, ok in e["calibrated"].items() if not ok]
    score = "-" if e["score"] is None else f"{e['score']:.2f}"
    bench = "-" if e.get("bench_p50") is None else f"{e['bench_p50']:.1f} m"
    return (f"p50 {e['p50_error'] * 100:+.1f} %, spread {e['spread_ratio']:.2f}, "
            f"KS {e['ks']:.3f}, zones {z['slope'] * 100:.0f}/{z['bench'] * 100:.0f}/"
            f"{z['floor'] * 100:.0f} %, bench stops p50 {bench}, score {score}: "
            + ("all four ok" if not failed else "FAIL " + ", ".join(failed)))


def _metres(v) -> str:
    return "-" if v is None else f"{v:.1f} m"


def _field_rho(r: dict) -> str:
    rho = r["library"].get("size_field_rho")
    return "-" if rho is None else f"{rho:+.2f}"


def _largest_rho(r: dict) -> str:
    rhos = [e["size_rho"] for e in r["sets"] if e["size_rho"] is not None]
    return "-" if not rhos else f"{max(rhos):+.2f}"


def format_feasibility(r: dict) -> str:
    """The printed outcome of :func:`feasibility_probe`."""
    s, p = r["settings"], r["passes"]
    n = s["sets"]
    lines = [f"Feasibility probe: {n} Latin-hypercube sets of {len(s['ranges'])} parameters "
             f"on all {s['blocks']} blocks x {s['events']} events (seed {s['seed']}, probe "
             f"seed {s['probe_seed']}; options shape={s['shape']}, rest_stop={s['rest_stop']}"
             f"), {r['seconds']:.0f} s",
             "  in sample and a search over the box, not a validation",
             f"  field: bench stops p50 {_metres(r.get('field_bench_p50'))}",
             f"  library: {_line(r['library'])}",
             f"  sets meeting each calibrated target: p50 {p['p50']}, spread {p['spread']}, "
             f"KS {p['ks']}, zones {p['zones']}; all four: {p['all']} of {n}",
             f"  sets whose size dependence is consistent with the field's (Spearman rho of "
             f"runout on mass, field {_field_rho(r)}): {p['size_consistent']} of {n}; the "
             f"largest simulated median rho {_largest_rho(r)}",
             f"  the share of the box where one evaluation passes all four: below "
             f"{r['share_bound'] * 100:.2f} % (one-sided exact 95 % bound; in sample)"]
    f = r["front"]
    if f["lowest_ks_set"] is not None:
        lines.append(f"  lowest KS with p50, spread and zones ok: {_line(f['lowest_ks_set'])}")
    else:
        lines.append("  no set meets p50, spread and zones together")
    if f["lowest_p50_set"] is not None:
        lines.append(f"  lowest p50 error with KS, spread and zones ok: "
                     f"{_line(f['lowest_p50_set'])}")
    else:
        lines.append("  no set meets KS, spread and zones together")
    if r["confirmed"]:
        lines.append(f"  every passing set and the {s['confirm']} best by the targets score, "
                     f"again on seed {s['seed'] + 1} (in sample, not a validation):")
    for c in r["confirmed"]:
        lines.append(f"    set {c['index']}: {_line(c['first'])}")
        lines.append(f"      again: {_line(c['again'])}")
    return "\n".join(lines)


def write_feasibility(r: dict, out) -> Path:
    """Write ``feasibility.json`` and ``feasibility.txt`` into the folder ``out``; returns
    the folder."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    (out / "feasibility.json").write_text(json.dumps(r, indent=2, default=float))
    (out / "feasibility.txt").write_text(format_feasibility(r) + "\n")
    return out
