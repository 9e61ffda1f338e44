"""Validation on field data: profile P1 of the Authume quarry tests.

``python -m simulator authume-report [--data DIR] [--out DIR] [--events N] [--mapping FILE]``
runs the 41 measured blocks of P1 (Garcia et al. 2022, Data in Brief; the data stay outside
the project, in ``../shared/data/authume``) on the quarry's DEM, UNCALIBRATED, twice:

- ``current defaults``: today's ``Material()`` on every cell (rolling resistance off);
- ``library``: the material library on the three substrate classes of the zones raster
  (1 vegetated slope, 2 hard ground: rock wall and compacted quarry floor, 3 rocky slope or
  scree), by a land-cover mapping file (``simulator/landcover/authume.yaml`` unless
  ``--mapping``).

It compares the runouts with the 41 measured stops BY DISTRIBUTION
(:mod:`simulator.authume_metrics`: percentiles with the field's order-statistic intervals, the
spread p90 - p10, KS against its critical value, CRPS per block, the PIT histogram per block,
the lateral scatter across the fall line, the slope / bench / floor shares of
:mod:`simulator.authume_zones` with binomial intervals; epsilon of the thesis's Eq. 4.21 on
the runout curve for comparison), judges the targets (:data:`TARGETS`,
:data:`CALIBRATED_TARGETS`) ok / FAIL, and writes ``report.json``, ``report.txt`` and three
figures (``runout_cdf.png``, ``pit.png``, ``stops_hillshade.png``) into the output folder.

``authume-report --calibrate [--holdout]`` calibrates the library mapping on P1 with the CRPS
as the objective (:func:`calibrate_p1`; :data:`CALIBRATION_RANGES`), with ``--holdout`` on
one half of the blocks (:func:`holdout_split`), and reports the other half against the
uncalibrated targets (:func:`holdout_report`). On Celery: ``scripts/calibrate_authume.py
--celery``.

The experiment as it is simulated (each choice stated, none fitted):

- Blocks: the CSV's masses; volume = mass / density with the stated density (2650 kg/m3,
  limestone; the blocks' bounding boxes give a median of 1,940 kg/m3, so they are not the
  volumes); no fragmentation (the data are stop points of whole blocks).
- Release: the data set gives one point per block, the centre of the four drop positions of
  the published simulations, a 4 x 4 m square, 6.56 m above the DEM (the CSV): event k drops
  all 41 blocks from corner k % 4, each within 0.5 m of it, from rest (0.2 m/s and 0.2 rad/s
  perturbations: the ``Releases`` defaults).
- Runout: the horizontal distance from the CSV's release point, as the data set measures it.
- Events: releases 0..N-1 of one seed, each with its own random streams (ADR 0007).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from simulator import authume_metrics as metrics
from simulator import calibration as cal
from simulator.authume_metrics import CALIBRATED_TARGETS, TARGETS
from simulator.errors import ParameterError
from simulator.params import Material, Releases, SimulationParams
from simulator.terrain import Terrain

__all__ = ["AuthumeData", "load_authume", "default_data_dir", "authume_report",
           "format_report", "AUTHUME_DIR", "DEFAULT_MAPPING", "FIELD_SUMMARY", "TARGETS",
           "CALIBRATED_TARGETS", "DATA_FILES", "calibration_scene", "calibration_target",
           "calibrated_mapping", "RUNOUT_WEIGHTS", "run_verdicts", "run_targets",
           "verdict_text", "pooled_run", "CROSS_VALIDATED"]

DATA_FILES = ("authume_dem_0p5m.tif", "authume_zones_0p5m.tif", "authume_P1_blocks.csv")
#: The data set's own summary of P1 (README): m.
FIELD_SUMMARY = dict(p10=36.4, p50=40.7, p90=61.8, min=3.5, max=70.5)
#: The library's Authume mapping (class -> preset).
DEFAULT_MAPPING = Path(__file__).parent / "landcover" / "authume.yaml"
ZONE_NAMES = {1: "vegetated slope", 2: "hard ground (rock wall, compacted floor)",
              3: "rocky slope / scree"}
DENSITY = 2650.0          # kg/m3
DROP_SQUARE = 4.0         # m, side of the square of the four drop positions
JITTER = 0.5              # m, around each drop position


def default_data_dir() -> Path:
    """``$ROCKRISK_AUTHUME_DATA``, else the first of ``<repo>/../shared/data/authume`` and
    ``<repo>/../../shared/data/authume`` (a worktree) that exists, else the first."""
    env = os.environ.get("ROCKRISK_AUTHUME_DATA")
    if env:
        return Path(env)
    repo = Path(__file__).resolve().parent.parent
    candidates = [repo.parent / "shared" / "data" / "authume",
                  repo.parent.parent / "shared" / "data" / "authume"]
    for c in candidates:
        if c.is_dir():
            return c
    return candidates[0]


AUTHUME_DIR = default_data_dir()


@dataclass
class AuthumeData:
    """The Authume P1 experiment: terrain, blocks, release and measured stops.

    Attributes
    ----------
    terrain : Terrain
        DEM (m) with the zones raster as land cover (1, 2, 3; 0 outside).
    mass_kg : ndarray of shape (n,)
    dims_m : ndarray of shape (n, 3)
        Bounding-box edges L1, L2, L3 (m).
    release_point : tuple of float
        (x, y), m: the centre of the four drop positions.
    release_height : float
        m above the DEM.
    stops : ndarray of shape (n, 2)
        Measured stop points (x, y), m.
    source : str
        Where the data came from.
    footprint : tuple of (float, int), optional
        (radius m, refine) when ``terrain`` is the ground under a block's footprint
        (:meth:`with_footprint`); None: the DEM itself.
    """

    terrain: Terrain
    mass_kg: np.ndarray
    dims_m: np.ndarray
    release_point: tuple
    release_height: float
    stops: np.ndarray
    source: str = ""
    footprint: tuple | None = None

    def __post_init__(self):
        self.mass_kg = np.asarray(self.mass_kg, dtype=np.float64)
        self.dims_m = np.asarray(self.dims_m, dtype=np.float64).reshape(-1, 3)
        self.stops = np.asarray(self.stops, dtype=np.float64).reshape(-1, 2)
        n = len(self.mass_kg)
        if n == 0 or len(self.dims_m) != n or len(self.stops) != n:
            raise ParameterError(f"Authume data: {n} masses, {len(self.dims_m)} dimension rows "
                                 f"and {len(self.stops)} stops: they must match and be > 0")
        if not np.all(self.mass_kg > 0):
            raise ParameterError("Authume data: every block mass must be > 0 kg")
        self.release_point = (float(self.release_point[0]), float(self.release_point[1]))
        self.release_height = float(self.release_height)

    @property
    def n_blocks(self) -> int:
        return len(self.mass_kg)

    @property
    def field_runout(self) -> np.ndarray:
        """Horizontal runout (m) of the measured stops from the release point."""
        return np.hypot(self.stops[:, 0] - self.release_point[0],
                        self.stops[:, 1] - self.release_point[1])

    def volumes(self, density: float = DENSITY) -> np.ndarray:
        """Block volumes, m3: mass / density (kg/m3)."""
        return self.mass_kg / float(density)

    def bounding_box_density(self) -> float:
        """Median of mass / (L1 L2 L3), kg/m3 (a bounding box exceeds the block's volume)."""
        return float(np.median(self.mass_kg / np.prod(self.dims_m, axis=1)))

    def subset(self, blocks) -> AuthumeData:
        """The experiment restricted to the blocks of indices ``blocks`` (in that order)."""
        idx = np.asarray(blocks, dtype=np.int64)
        if idx.size == 0 or idx.min() < 0 or idx.max() >= self.n_blocks:
            raise ParameterError(f"a subset needs block indices in 0..{self.n_blocks - 1}")
        return AuthumeData(terrain=self.terrain, mass_kg=self.mass_kg[idx],
                           dims_m=self.dims_m[idx], release_point=self.release_point,
                           release_height=self.release_height, stops=self.stops[idx],
                           source=self.source, footprint=self.footprint)

    def with_footprint(self, radius: float, refine: int = 3) -> AuthumeData:
        """The experiment on the ground under a block of footprint radius ``radius`` (m; on a
        grid ``refine`` times finer): :func:`simulator.footprint.footprint_terrain` of the DEM
        (docs/adr/0023), for the simulated runs and the field's zones alike (the zones'
        heights are read on it); the calibration scene carries it (``terrain.footprint``).
        Radius 0 with refine 1: the DEM itself; radius 0 with a larger refine: the refined
        grid alone (a control of the refinement's own effect)."""
        if self.footprint is not None:
            raise ParameterError("the data already stand on a footprint terrain")
        if float(radius) == 0.0 and refine == 1:
            return self
        from simulator.footprint import footprint_terrain

        return dataclasses.replace(self, terrain=footprint_terrain(self.terrain, radius, refine),
                                   footprint=(float(radius), int(refine)))

    def drop_corners(self, side: float = DROP_SQUARE) -> np.ndarray:
        """(4, 2) corners, m, of the square of drop positions around the release point."""
        x, y = self.release_point
        h = 0.5 * side
        return np.array([[x - h, y - h], [x + h, y - h], [x + h, y + h], [x - h, y + h]])

    def lever_scales(self, density: float = DENSITY) -> np.ndarray:
        """Each block's lever scale epsilon_b = (L1 / 2) / R (-, docs/adr/0021): half its
        longest bounding-box edge L1 (m) over the radius R = (3 V / (4 pi))^(1/3) (m) of the
        sphere of its volume V = mass / ``density`` (m3), the kernel's lumped mass.

        The reading: the off-centre law (docs/adr/0020) strikes the equivalent sphere
        (k^2 = I / m = 2/5 R^2) at a lever arm along the direction of travel; a block
        tumbling end over end meets the ground with a corner or an edge at most half its
        longest dimension from its centre, so that is its largest lever, and the arm of one
        impact is ``epsilon_b R U(-1, 1)`` (times the ground's ``lever_share``). A cube has
        0.81, P1's blocks 0.93-2.13 (median 1.14). The bounding box's longest edge is the
        block's own (its volume is not: ``bounding_box_density``)."""
        radius = np.cbrt(0.75 * self.volumes(density) / np.pi)
        return 0.5 * np.max(self.dims_m, axis=1) / radius

    def releases(self, density: float = DENSITY, jitter: float = JITTER,
                 shape: bool = False) -> Releases:
        """Event k: all blocks from drop corner k % 4 (see the module docstring); with
        ``shape``, each block carries its lever scale (:meth:`lever_scales`)."""
        return Releases(self.drop_corners(), volumes=self.volumes(density),
                        height=self.release_height, velocity=(0.0, 0.0, 0.0), jitter=jitter,
                        levers=self.lever_scales(density) if shape else None)


def _read_blocks(path: Path) -> dict:
    need = ("mass_kg", "L1_m", "L2_m", "L3_m", "release_x", "release_y",
            "release_height_above_dem_m", "stop_x", "stop_y")
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    if not rows:
        raise ParameterError(f"{path}: no blocks")
    missing = [c for c in need if c not in rows[0]]
    if missing:
        raise ParameterError(f"{path}: missing column(s) {missing}")
    try:
        cols = {c: np.array([float(r[c]) for r in rows]) for c in need}
    except ValueError as exc:
        raise ParameterError(f"{path}: a value is not a number: {exc}") from None
    for c in ("release_x", "release_y", "release_height_above_dem_m"):
        if np.ptp(cols[c]) > 1e-6:
            raise ParameterError(f"{path}: the blocks have different {c}: this report "
                                 f"expects one release point")
    return cols


def load_authume(data_dir=None) -> AuthumeData:
    """Read the Authume P1 data from ``data_dir`` (default :func:`default_data_dir`).

    Raises
    ------
    FileNotFoundError
        When the folder or one of :data:`DATA_FILES` is missing.
    """
    d = Path(data_dir) if data_dir is not None else default_data_dir()
    missing = [f for f in DATA_FILES if not (d / f).exists()]
    if missing:
        raise FileNotFoundError(f"Authume data not found at {d} (missing {', '.join(missing)})")
    terrain = Terrain.from_geotiff(d / DATA_FILES[0], landcover=d / DATA_FILES[1])
    b = _read_blocks(d / DATA_FILES[2])
    return AuthumeData(terrain=terrain, mass_kg=b["mass_kg"],
                       dims_m=np.stack([b["L1_m"], b["L2_m"], b["L3_m"]], axis=1),
                       release_point=(b["release_x"][0], b["release_y"][0]),
                       release_height=b["release_height_above_dem_m"][0],
                       stops=np.stack([b["stop_x"], b["stop_y"]], axis=1), source=str(d))


# --------------------------------------------------------------------------------------------
# The report
# --------------------------------------------------------------------------------------------
def _run(data: AuthumeData, params: SimulationParams, terrain: Terrain, *, events, seed,
         density, progress=None, field=None, shape=False) -> dict:
    """One configuration over ``events`` drops of every block (with ``shape``, each with its
    lever scale, :meth:`AuthumeData.lever_scales`): its stops, runouts (m, from the release
    point), per-block runouts, epsilon, end states; with ``field``
    (:func:`simulator.authume_metrics.field_summary`), the metrics by distribution."""
    from simulator.core import simulate

    t0 = time.perf_counter()
    res = simulate(terrain, data.releases(density, shape=shape), params, fragmentation=False,
                   seed=seed, n_releases=events, progress=progress)
    secs = time.perf_counter() - t0
    d = res.deposits
    runout = np.hypot(d["x"] - data.release_point[0], d["y"] - data.release_point[1])
    curves = [cal.ecdf_curve(runout[d["release"] == k]) for k in range(events)
              if np.any(d["release"] == k)]
    field_curve = cal.ecdf_curve(data.field_runout)
    eps = cal.epsilon(cal.mean_curve(curves), field_curve)
    status = np.bincount(d["status"].astype(np.int64), minlength=4)
    zone = None
    if terrain.landcover is not None:
        rows, cols = terrain.cell_index(d["x"], d["y"])
        ok = rows >= 0
        z = np.zeros(len(d), dtype=np.int64)
        z[ok] = terrain.landcover[rows[ok], cols[ok]]
        zone = {str(k): int(np.sum(z == k)) for k in np.unique(z)}
    ensembles = metrics.block_ensembles(d, data.release_point, data.n_blocks)
    out = dict(runout=runout, x=d["x"], y=d["y"], release=d["release"], ensembles=ensembles,
               percentiles=metrics.percentiles(runout), epsilon_runout=eps, seconds=secs,
               blocks=int(len(d)),
               status=dict(stopped=int(status[0]), exited=int(status[2]), limit=int(status[3])),
               stops_by_zone=zone, rolling_stops=int(res.stats.get("rolling_stops", 0)))
    if field is not None:
        out["metrics"] = metrics.run_metrics(data, field, runout, d["x"], d["y"], ensembles)
    return out


#: The label of a run pooled over the folds of a cross-validation (:func:`pooled_run`).
CROSS_VALIDATED = "pooled out of fold"


def pooled_run(data: AuthumeData, parts, field: dict) -> dict:
    """One run of all of ``data``'s blocks from ``parts`` = [(block indices, :func:`_run`
    output on ``data.subset(indices)``), ...] that cover every block once (a cross-validation:
    each half run with the set calibrated on the other): the stops pooled, each block's
    ensemble back in ``data``'s order, epsilon over the pooled events, the end states summed,
    and the metrics against the whole field (``field``)."""
    order = np.concatenate([np.asarray(i, dtype=np.int64) for i, _ in parts])
    if np.sort(order).tolist() != list(range(data.n_blocks)):
        raise ParameterError("the parts of a pooled run must cover every block once")
    ensembles = [None] * data.n_blocks
    for idx, r in parts:
        for i, e in zip(idx, r["ensembles"], strict=True):
            ensembles[int(i)] = e
    cat = {k: np.concatenate([r[k] for _, r in parts]) for k in ("runout", "x", "y", "release")}
    curves = [cal.ecdf_curve(cat["runout"][cat["release"] == k])
              for k in np.unique(cat["release"])]
    zone_sum: dict = {}
    for _, r in parts:
        for k, v in (r["stops_by_zone"] or {}).items():
            zone_sum[k] = zone_sum.get(k, 0) + v
    return dict(**cat, ensembles=ensembles, percentiles=metrics.percentiles(cat["runout"]),
                epsilon_runout=cal.epsilon(cal.mean_curve(curves),
                                           cal.ecdf_curve(data.field_runout)),
                seconds=sum(r["seconds"] for _, r in parts),
                blocks=sum(r["blocks"] for _, r in parts),
                status={k: sum(r["status"][k] for _, r in parts) for k in parts[0][1]["status"]},
                stops_by_zone=zone_sum or None,
                rolling_stops=sum(r["rolling_stops"] for _, r in parts),
                metrics=metrics.run_metrics(data, field, cat["runout"], cat["x"], cat["y"],
                                            ensembles))


def authume_report(data=None, *, events: int = 40, seed: int = 1, mapping=None,
                   density: float = DENSITY, out=None, figures: bool = True,
                   progress=None, calibrated=None, calibrated_params: dict | None = None,
                   calibrated_on: int | None = None, title: str | None = None,
                   stem: str | None = None, shape: bool = False,
                   rest_stop: bool = False) -> dict:
    """Run P1 uncalibrated with today's defaults and with the material library (and, with
    ``calibrated``, with a calibrated mapping too), judged by distribution
    (:mod:`simulator.authume_metrics`).

    Parameters
    ----------
    data : AuthumeData or path, optional
        The experiment, or the folder to read it from (default :func:`default_data_dir`).
    events : int
        Events (each one drop of every block).
    seed : int
    mapping : path or dict, optional
        Land-cover mapping for the library run (default :data:`DEFAULT_MAPPING`).
    density : float
        kg/m3.
    out : path, optional
        Folder for ``report.json``, ``report.txt`` and the PNG figures.
    figures : bool
        Write the figures (needs matplotlib).
    calibrated : path or dict, optional
        A calibrated land-cover mapping (``authume-report --calibrate`` and
        ``scripts/calibrate_authume.py`` write one): a third run, ``calibrated``, judged
        against the calibrated targets too (:data:`CALIBRATED_TARGETS`).
    calibrated_params : dict, optional
        Scalar SimulationParams fields of the calibrated set (``stop_speed``, ...), applied
        to the calibrated run only.
    calibrated_on : int, optional
        How many of these blocks the calibrated set was fitted on: 0 (a held-out half), its
        verdicts are a validation; else (or None: unknown) an in-sample fit (:func:`run_verdicts`).
    title : str, optional
        What the blocks are (default: "Authume P1"), in the text report.
    stem : str, optional
        Suffix of the files written (default: ``_calibrated`` with ``calibrated``, else none):
        ``report<stem>.json``, ``runout_cdf<stem>.png``, ...
    shape, rest_stop : bool
        The options of docs/adr/0021, off by default, in every run: the blocks' own lever
        scales (:meth:`AuthumeData.lever_scales`), ``SimulationParams.rest_stop``.

    Returns
    -------
    dict
        JSON-serialisable: the field's summary (percentiles and their intervals, KS critical
        value, fall line, lateral scatter, zones and their intervals), the pass rates of a
        perfect model at this sample size (``perfect_model``:
        :func:`simulator.authume_metrics.perfect_model`), per run the metrics by
        distribution, epsilon, the verdicts (:func:`run_verdicts`), end states and stops per
        land-cover class; the settings.
    """
    from simulator import materials

    if events < 1:
        raise ParameterError(f"events must be >= 1, got {events}")
    if not isinstance(data, AuthumeData):
        data = load_authume(data)
    mapping_src = DEFAULT_MAPPING if mapping is None else mapping
    lib = materials.load_mapping(mapping_src)
    cal_map = materials.load_mapping(calibrated) if calibrated is not None else None
    runs = _report_runs(data, SimulationParams(density=density, rest_stop=rest_stop), lib,
                        cal_map, calibrated_params)
    field = metrics.field_summary(data)
    report = _report_head(data, field, events=events, seed=seed, density=density,
                          mapping_src=mapping_src, title=title,
                          options=dict(shape=bool(shape), rest_stop=bool(rest_stop)))
    raw = {label: _run(data, params, terrain, events=events, seed=seed, density=density,
                       progress=progress, field=field, shape=shape)
           for label, (params, terrain, _) in runs.items()}
    report["runs"] = {label: _run_entry(raw[label], runs[label][2], label, data.n_blocks,
                                        calibrated_on) for label in runs}
    if out is not None:
        if stem is None:
            stem = "_calibrated" if calibrated is not None else ""
        _write_report(report, data, raw, Path(out), figures=figures, suffix=stem)
    return report


def _report_head(data: AuthumeData, field: dict, *, events, seed, density, mapping_src, title,
                 options) -> dict:
    """The report's fields before its runs: what was run, the field's summary, the targets,
    the perfect model's pass rates, the options of docs/adr/0021."""
    return dict(
        title=title or "Authume P1", data=data.source, blocks=data.n_blocks, events=events,
        seed=seed, density=density,
        mapping=str(mapping_src) if not isinstance(mapping_src, dict) else "inline",
        bounding_box_density=data.bounding_box_density(), field=field,
        targets=TARGETS, calibrated_targets=CALIBRATED_TARGETS,
        perfect_model=_perfect_model(data, field, events),
        options={**options, "footprint_m": 0.0 if data.footprint is None
                 else data.footprint[0],
                 "footprint_refine": 1 if data.footprint is None else data.footprint[1]})


def _run_entry(r: dict, mats: dict, label: str, n_blocks: int, calibrated_on) -> dict:
    """The report's entry of one run (:func:`_run`'s output ``r``): materials, metrics,
    epsilon, verdicts (:func:`run_verdicts`), end states, timings."""
    m = r["metrics"]
    return dict(materials=mats, **m, epsilon_runout=r["epsilon_runout"],
                **run_verdicts(m, label, n_blocks, calibrated_on), status=r["status"],
                stops_by_zone=r["stops_by_zone"], rolling_stops=r["rolling_stops"],
                blocks=r["blocks"], seconds=r["seconds"])


def _perfect_model(data: AuthumeData, field: dict, events: int) -> dict:
    """The perfect model's pass rates at the report's sizes: n field stops, m = n x
    ``events`` simulated ones (:func:`simulator.authume_metrics.perfect_model`)."""
    return metrics.perfect_model(data.stops, data.release_point,
                                 metrics.field_zone_labels(data, field),
                                 m=data.n_blocks * events)


def run_verdicts(m: dict, label: str, n_blocks: int, calibrated_on: int | None) -> dict:
    """The verdicts of one run's metrics ``m``, under keys that say what they are.

    - an uncalibrated run: ``within_targets`` (the uncalibrated targets; a validation);
    - ``calibrated`` judged on blocks it was fitted on (``calibrated_on`` > 0 or None):
      ``in_sample_fit`` = {uncalibrated_targets, calibrated_targets, blocks, fitted_blocks}:
      an in-sample fit, NOT a validation;
    - ``calibrated`` on blocks it never saw (``calibrated_on`` 0, the held-out half):
      ``held_out_validation`` = {uncalibrated_targets, blocks}: the validation verdict;
    - :data:`CROSS_VALIDATED` (every block simulated with the set calibrated on the other
      half, :func:`pooled_run`): ``pooled_out_of_fold`` = {uncalibrated_targets,
      calibrated_targets, blocks}. Its per-block scores (CRPS, PIT) are out of sample; its
      distribution verdicts are NOT a validation: each half's stops were fitted by one of
      the two sets, and the pool is judged against both halves (a set that copies its half
      passes them). The validation is each fold's held-out verdict.
    """
    if label == CROSS_VALIDATED:
        return dict(pooled_out_of_fold=dict(uncalibrated_targets=metrics.verdicts(m),
                                          calibrated_targets=metrics.calibrated_verdicts(m),
                                          blocks=n_blocks))
    if label != "calibrated":
        return dict(within_targets=metrics.verdicts(m))
    if calibrated_on == 0:
        return dict(held_out_validation=dict(uncalibrated_targets=metrics.verdicts(m),
                                             blocks=n_blocks))
    return dict(in_sample_fit=dict(uncalibrated_targets=metrics.verdicts(m),
                                   calibrated_targets=metrics.calibrated_verdicts(m),
                                   blocks=n_blocks, fitted_blocks=calibrated_on))


def run_targets(run: dict) -> dict:
    """The uncalibrated-target verdicts of a report's run, whichever key holds them."""
    for key in ("within_targets", "in_sample_fit", "held_out_validation", "pooled_out_of_fold"):
        if key in run:
            v = run[key]
            return v if key == "within_targets" else v["uncalibrated_targets"]
    raise ParameterError("a run without verdicts")


def _mapping_labels(mapping) -> dict:
    """What a land-cover mapping puts where, for the report: class (zone name) -> preset; a
    class made by the mapping's ``slope_split`` is named by its source and threshold."""
    names = dict(ZONE_NAMES)
    for r in mapping.slope_split:
        names[r.source] = f"{names.get(r.source, '?')}, up to {r.steeper_than_deg:g} deg"
        names[r.target] = (f"class {r.source} steeper than {r.steeper_than_deg:g} deg"
                           + (f"; and {ZONE_NAMES[r.target]}" if r.target in ZONE_NAMES
                              else ""))
    return {**{f"class {k} ({names.get(k, '?')})": v
               for k, v in sorted(mapping.labels.items())},
            "other cells": mapping.default_label}


def _report_runs(data, base, lib, cal_map, cal_params=None) -> dict:
    """{run label: (parameters, terrain, materials shown)}: today's defaults on every cell, the
    library's mapping, and (``cal_map`` not None) the calibrated mapping (with the scalar
    SimulationParams ``cal_params``)."""
    t = data.terrain
    no_landcover = Terrain(t.elevation, t.transform, t.crs)
    runs = {
        "current defaults": (dataclasses.replace(base, default_material=Material()),
                             no_landcover, {"all cells": "Material() (rockrisk-default)"}),
        "library": (lib.apply(base), lib.split_terrain(t), _mapping_labels(lib)),
    }
    if cal_map is not None:
        params = cal_map.apply(base)
        if cal_params:
            params = cal.apply_parameters(params, cal_params)
        runs["calibrated"] = (params, cal_map.split_terrain(t), _mapping_labels(cal_map))
    return runs


def _write_report(report, data, raw, out: Path, *, figures: bool, suffix: str) -> None:
    """``report<suffix>.json`` and ``.txt`` (and the figures) into ``out``; the files
    written are listed in ``report["files"]``."""
    from simulator import authume_figures

    out.mkdir(parents=True, exist_ok=True)
    files = []
    if figures:
        files += authume_figures.figures(data, report, raw, out, suffix=suffix)
    stem = f"report{suffix}"
    report["files"] = [str(f) for f in files] + [str(out / f"{stem}.json"),
                                                  str(out / f"{stem}.txt")]
    (out / f"{stem}.json").write_text(json.dumps(report, indent=2))
    (out / f"{stem}.txt").write_text(format_report(report) + "\n")


def _ok(flag: bool) -> str:
    return "ok" if flag else "FAIL"


def _interval(iv) -> str:
    lo, hi = iv.get("low"), iv.get("high")
    return f"[{'-inf' if lo is None else f'{lo:.1f}'}, {'inf' if hi is None else f'{hi:.1f}'}]"


def _field_lines(r: dict) -> list[str]:
    f = r["field"]
    z = f["zones"]
    iv = f["intervals"]
    return [
        f"field: {f['n']} stops; p10 / p50 / p90 {f['p10']:.1f} / {f['p50']:.1f} / "
        f"{f['p90']:.1f} m (order-statistic 95 % intervals {_interval(iv['p10'])}, "
        f"{_interval(iv['p50'])}, {_interval(iv['p90'])}); spread p90-p10 {f['spread']:.1f} m",
        f"  KS 95 % critical value for n = {f['n']}: {f['ks_critical']:.3f} (exact one-sample "
        f"Kolmogorov; asymptotic 1.358/sqrt(n) = {f['ks_critical_asymptotic']:.3f})",
        f"  fall line (mean direction release -> field stops) ({f['fall_line'][0]:+.3f}, "
        f"{f['fall_line'][1]:+.3f}); lateral scatter (sd across it) {f['lateral_sd']:.2f} m",
        "  zones (DEM heights against the walls' mid-heights "
        f"{f['zone_levels'][0]:.1f} / {f['zone_levels'][1]:.1f} m): "
        + ", ".join(f"{k} {v['count']} ({100 * v['share']:.0f} %, Wilson "
                    f"{100 * f['zone_confidence']:.1f} % "
                    f"{100 * v['interval'][0]:.0f}-{100 * v['interval'][1]:.0f} %)"
                    for k, v in z.items())
        + " (Bonferroni: the three together 95 %)",
    ]


def verdict_text(ok: dict, perfect: dict) -> str:
    """Verdicts ``ok`` {target: bool} next to a perfect model's pass rates ``perfect``
    (:func:`simulator.authume_metrics.perfect_model`): ``p50 ok (perfect 97 %), ... ->
    FAIL (a perfect model passes all 82 %)``."""
    return (", ".join(f"{k} {_ok(v)} (perfect {100 * perfect[k]:.0f} %)" for k, v in ok.items())
            + f" -> {_ok(all(ok.values()))} (a perfect model passes all "
              f"{100 * perfect['all']:.0f} %)")


def _judged(flag: bool, rate: float) -> str:
    """A verdict and the pass rate of a perfect model: ``ok; perfect 93 %``."""
    return f"{_ok(flag)}; perfect {100 * rate:.0f} %"


def _run_heading(label: str, run: dict) -> str:
    if "in_sample_fit" in run:
        f = run["in_sample_fit"]
        fitted = ("an unknown number" if f["fitted_blocks"] is None
                  else f"{f['fitted_blocks']}")
        return (f"{label} (IN-SAMPLE FIT: judged on {f['blocks']} blocks, {fitted} of them "
                f"calibrated on; not a validation):")
    if "held_out_validation" in run:
        return (f"{label} (HELD-OUT VALIDATION: {run['held_out_validation']['blocks']} blocks "
                f"the calibration never saw):")
    if "pooled_out_of_fold" in run:
        return (f"{label} (each of the {run['pooled_out_of_fold']['blocks']} blocks simulated "
                f"with the set calibrated on the other half: its CRPS and PIT per block are out "
                f"of sample, its distribution verdicts are not):")
    return f"{label}:"


def _reading(run: dict) -> str:
    """How a run's verdicts read: `` (in-sample fit)``, `` (the validation)`` or nothing."""
    return (" (in-sample fit)" if "in_sample_fit" in run
            else " (the validation)" if "held_out_validation" in run
            else " (pooled; not a validation)" if "pooled_out_of_fold" in run else "")


def _run_lines(label: str, run: dict, perfect: dict) -> list[str]:
    p, ok = run["percentiles"], run_targets(run)
    pu = perfect["uncalibrated"]
    pit = run["pit"]
    zones_txt = ", ".join(f"{k} {100 * v['share']:.0f} %{'' if v['inside'] else ' (out)'}"
                          for k, v in run["zones"].items())
    lines = [
        _run_heading(label, run),
        f"  p10 / p50 / p90 {p['p10']:.1f} / {p['p50']:.1f} / {p['p90']:.1f} m; median "
        f"{100 * run['p50_error']:+.1f} % [{_judged(ok['p50'], pu['p50'])}]; spread "
        f"{run['spread']:.1f} m, ratio {run['spread_ratio']:.3f} "
        f"[{_judged(ok['spread'], pu['spread'])}]",
        f"  KS {run['ks']:.3f} vs {run['ks_critical']:.3f} [{_judged(ok['ks'], pu['ks'])}]; CRPS "
        f"{run['crps_m']:.2f} m; epsilon (Eq. 4.21) {run['epsilon_runout']:.4f} (its noise "
        f"floor for {run['pit']['n']} stops drawn from this simulation: median "
        f"{run['epsilon_noise']['median']:.3f}, p90 {run['epsilon_noise']['p90']:.3f})",
        f"  PIT per block {pit['histogram']} (10 bins): outer deciles "
        f"{100 * pit['outer_share']:.0f} % (20 % expected; Wilson "
        f"{100 * pit['outer_interval'][0]:.0f}-{100 * pit['outer_interval'][1]:.0f} %), "
        f"below 0.1 {100 * pit['below_p10']:.0f} %, above 0.9 {100 * pit['above_p90']:.0f} %:"
        f" {pit['shape']}",
        f"  lateral scatter {run['lateral_sd']:.2f} m, ratio {run['lateral_ratio']:.3f} "
        f"[{_judged(ok['lateral'], pu['lateral'])}]; zones {zones_txt}",
        _size_line(run.get("size_dependence")),
        f"  uncalibrated targets{_reading(run)}: {_ok(all(ok.values()))} (a perfect model "
        f"passes all four {100 * pu['all']:.0f} % of the time)",
    ]
    if "in_sample_fit" in run:
        c, pc = run["in_sample_fit"]["calibrated_targets"], perfect["calibrated"]
        lines.append("  calibrated targets (in-sample fit): " + verdict_text(c, pc))
    if "pooled_out_of_fold" in run:
        c, pc = run["pooled_out_of_fold"]["calibrated_targets"], perfect["calibrated"]
        lines.append("  calibrated targets (pooled; not a validation): " + verdict_text(c, pc))
    return lines


def _size_line(sd: dict | None) -> str:
    """The size-dependence check (docs/adr/0019): a diagnostic of the law, not a verdict target."""
    if sd is None:
        return "  size dependence: not computed (blocks with different numbers of stops)"
    s = sd["simulated"]
    return (f"  size dependence (Spearman rho of runout on mass, one runout per block): field "
            f"{sd['field']:+.2f}, simulated events median {s['median']:+.2f} (95 % of "
            f"{s['events']} events in {s['range95'][0]:+.2f} to {s['range95'][1]:+.2f}) "
            f"[{'consistent' if sd['inside'] else 'INCONSISTENT'}]")


def _perfect_line(r: dict) -> str:
    pm = r["perfect_model"]
    return (f"perfect model (the field's own distribution, smoothed bootstrap with a "
            f"{pm['bandwidth_m']:.1f} m kernel; {pm['n']} field vs {pm['m']} simulated stops, "
            f"{pm['replicates']} replicates, seed {pm['seed']}): passes all uncalibrated "
            f"targets {100 * pm['uncalibrated']['all']:.0f} %, all calibrated targets "
            f"{100 * pm['calibrated']['all']:.0f} % of the time")


def _options_line(o: dict) -> str:
    """The off-by-default laws the runs use: docs/adr/0021's options and the footprint ground
    of docs/adr/0023."""
    fp, refine = o.get("footprint_m") or 0.0, o.get("footprint_refine") or 1
    ground = (f"ON, radius {fp:g} m, refine {refine}" if fp > 0 else
              f"off (the DEM refined {refine} times)" if refine > 1 else "off")
    return ("options (docs/adr/0021): per-block lever scales "
            f"{'ON' if o.get('shape') else 'off'}, rest stop rule "
            f"{'ON' if o.get('rest_stop') else 'off'}; footprint (docs/adr/0023) " + ground)


def format_report(r: dict) -> str:
    """The text report (``report.txt``, printed by ``authume-report``)."""
    title = "calibrated" if "calibrated" in r["runs"] else "uncalibrated"
    t = r["targets"]
    lines = [
        f"{r.get('title', 'Authume P1')}, {title}: {r['blocks']} blocks x {r['events']} events,"
        f" density {r['density']:g} kg/m3, no fragmentation (data: {r['data']})",
        f"targets (uncalibrated): median +-{int(t['p50'] * 100)} %, spread ratio in "
        f"[{t['spread'][0]}, {t['spread'][1]}], KS {t['ks']}, lateral ratio in "
        f"[{t['lateral'][0]}, {t['lateral'][1]}]",
        _options_line(r.get("options") or {}),
        "",
        *_field_lines(r),
        _perfect_line(r),
        "",
    ]
    for label, run in r["runs"].items():
        lines += _run_lines(label, run, r["perfect_model"])
    lines.append("")
    for label, run in r["runs"].items():
        mats = "; ".join(f"{k}: {v}" for k, v in run["materials"].items())
        lines.append(f"{label}: {mats}")
        lines.append(f"  end states {run['status']}, stops by land-cover class "
                     f"{run['stops_by_zone']}, rolling-friction stops {run['rolling_stops']}, "
                     f"{run['seconds']:.2f} s")
    if r.get("files"):
        lines.append("")
        lines.append("wrote " + ", ".join(r["files"]))
    return "\n".join(lines)

# --------------------------------------------------------------------------------------------
# The calibration on P1 (scripts/calibrate_authume.py; docs/adr/0009 "Calibrated on P1")
# --------------------------------------------------------------------------------------------
#: The objective of the P1 calibration: epsilon of Eq. 4.21 on the runout curve alone (the
#: blocks do not break: the RBSD is the released one, and the volume curve repeats the runout).
RUNOUT_WEIGHTS = {"rbsd": 0.0, "runout": 1.0, "cumulative_volume": 0.0, "cog_m": 0.0,
                  "fragments_rel": 0.0}


def calibration_scene(data: AuthumeData, dem, landcover, *, mapping=None,
                      density: float = DENSITY, jitter: float = JITTER, shape: bool = False,
                      rest_stop: bool = False) -> dict:
    """The P1 experiment as a scene mapping (``simulator.scene``) for the calibration
    machinery, in-process or on Celery (``CalibrationRun.scene``): the DEM and zones rasters
    by their paths on this server, the four drop corners, the blocks (volume = mass /
    density, m3; with ``shape`` their lever scales, :meth:`AuthumeData.lever_scales`), the
    mapping's materials (resolved to Material fields), ``rest_stop`` (docs/adr/0021), no
    fragmentation, runouts from the release point (``run.runout_from``) as the data set
    measures them. Both options off: the scene of every calibration before them. A mapping
    with a ``slope_split`` puts it under ``terrain`` (the scene splits the zones raster)."""
    from simulator import materials

    lib = materials.load_mapping(DEFAULT_MAPPING if mapping is None else mapping)
    releases = {"points": data.drop_corners().tolist(),
                "volumes": data.volumes(density).tolist(),
                "height": data.release_height, "velocity": [0.0, 0.0, 0.0], "jitter": jitter}
    if shape:
        releases["levers"] = data.lever_scales(density).tolist()
    extra = {"rest_stop": True} if rest_stop else {}
    terrain = {"dem": str(dem), "landcover": str(landcover)}
    if lib.slope_split:
        terrain["slope_split"] = lib.slope_split_json()
    if data.footprint is not None:
        terrain["footprint"] = {"radius": data.footprint[0], "refine": data.footprint[1]}
    return {
        "name": "authume-p1",
        "terrain": terrain,
        "releases": releases,
        "params": {"density": density, **extra,
                   "default_material": dataclasses.asdict(lib.default),
                   "materials": {str(k): dataclasses.asdict(m)
                                 for k, m in sorted(lib.classes.items())}},
        "run": {"fragmentation": False, "runout_from": list(data.release_point)},
    }


def calibration_target(data: AuthumeData, density: float = DENSITY):
    """The measured stops as a calibration target (runouts from the release point), with each
    block's measured runout (``block_runouts``, in the order of the scene's volumes) for the
    errors by distribution (KS, CRPS)."""
    return cal.Target.from_fragments(data.stops[:, 0], data.stops[:, 1], data.volumes(density),
                                     data.release_point,
                                     description=f"Authume P1, {data.n_blocks} measured stops",
                                     per_block=True)


def calibrated_mapping(best: dict, mapping=None) -> dict:
    """The land-cover mapping (file format) of a calibrated set: the mapping's presets with
    the calibrated ``field@code`` values as overrides of class ``code`` (a class the mapping
    does not list starts from its default), Material fields for every class and the default;
    the mapping's ``slope_split``, if any, kept.
    """
    from simulator import materials

    src = DEFAULT_MAPPING if mapping is None else mapping
    d = materials.read_mapping_file(src) if isinstance(src, (str, Path)) else dict(src)
    d = json.loads(json.dumps(d))  # a deep copy with string keys
    classes = {str(k): v for k, v in (d.get("classes") or {}).items()}
    default = d.get("default", materials.DEFAULT)

    def with_overrides(entry, fields):
        if isinstance(entry, str):
            return {"material": entry, "overrides": dict(fields)}
        entry = dict(entry)
        if "material" in entry:
            return {**entry, "overrides": {**(entry.get("overrides") or {}), **fields}}
        return {**entry, **fields}

    common = {k: float(v) for k, v in best.items() if k in cal.MATERIAL_FIELDS}
    per_class: dict[str, dict] = {}
    for k, v in best.items():
        if cal.CLASS_SEPARATOR in k:
            name, code = cal.split_parameter(k)
            per_class.setdefault(str(code), {})[name] = float(v)
    unknown = set(best) - set(common) - {k for k in best if cal.CLASS_SEPARATOR in k}
    if unknown:
        raise ParameterError(f"calibrated_mapping: only Material fields map to materials, got "
                             f"{sorted(unknown)}")
    if common:
        default = with_overrides(default, common)
        classes = {k: with_overrides(v, common) for k, v in classes.items()}
    for code, fields in per_class.items():
        classes[code] = with_overrides(classes.get(code, default), fields)
    out = {"default": default, "classes": {int(k): v for k, v in sorted(classes.items(),
                                                                       key=lambda kv: int(kv[0]))}}
    if d.get("slope_split"):
        out["slope_split"] = {int(k): v for k, v in d["slope_split"].items()}
    materials.mapping_from_dict(out)  # every value within its range
    return out
