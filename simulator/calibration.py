"""Calibration of simulator parameters against a deposit (thesis 4.3, 5.4; Matas et al. 2020).

Pure (NumPy only, no Django). The pieces:

- **Distributions of a deposit** (:func:`deposit_distributions`): the RBSD (percentage of the
  fragments, by number, with volume <= V, against log10 V in m3), the runout distribution
  (percentage of the fragments with runout <= r, against r in m) and the cumulative volume
  against runout (percentage of the deposited volume with runout <= r, against r in m). Each
  is a piecewise-linear curve ``(x, y)`` through the deposit's sorted values.
- **The mean over repetitions** (:func:`mean_curve`): one curve per stochastic repetition
  (seed / release stream), interpolated on a common grid of ``n`` points and averaged, as the
  thesis averages its 1000 simulations per parameter set.
- **epsilon** (:func:`epsilon`, thesis Eq. 4.21): ``(1/n) sum (O_i - E_i)^2 / E_i`` on ``n``
  = 1000 checkpoints spread evenly between the smallest and the largest x of *both* curves,
  each curve linearly interpolated there (constant beyond its ends). O is the simulation, E the
  field (target). A checkpoint with E_i = 0 cannot carry a relative error and is left out of
  the sum (the curves built here never have one: their first point is 100/m %).
- **Centre of gravity** of the deposit (volume-weighted x, y; m) and **number of fragments**
  (mean per event): errors ``cog_m`` (horizontal distance, m) and ``fragments_rel``
  (|N_sim - N_target| / N_target).
- **The search** (:class:`SearchPlan`): a seeded Latin hypercube over the parameter ranges,
  then refinement batches started at its best set: a seeded CMA-ES (default; optionally
  followed by compass "polish" batches) or a compass (pattern) search (+- step along every
  axis, step halved when a batch does not improve); then a one-at-a-time sensitivity batch
  around the best set (thesis Fig. 5.15). The plan is a pure function of its settings
  and the completed evaluations (in index order), so the same seed gives the same evaluations
  and the same best set whoever evaluates them, in any order, on any number of workers.
  :func:`calibrate` runs it in-process; ``risk.calibration`` runs every evaluation as a
  Celery task.

Parameters are named by :class:`simulator.Material` fields (``a1, a2, b1, b2, q1, q2, kna,
knb, et05, cone_deg, break_ratio, ...``; applied to the default material and every land-cover
material) or by scalar :class:`simulator.SimulationParams` fields (``stop_speed``, ...).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from simulator import plots
from simulator.errors import ParameterError
from simulator.params import Material, SimulationParams

__all__ = [
    "CHECKPOINTS", "CRITERIA", "EPSILON_CRITERIA", "COMBINE", "REFINE", "RESTART_FROM",
    "LOG_FLOORS", "LAW_COORDINATES", "DEFAULT_REFERENCES", "MATERIAL_FIELDS", "Target",
    "ParameterSpace", "SearchSettings", "SearchPlan", "Batch",
    "epsilon", "ecdf_curve", "deposit_distributions", "mean_curve", "centre_of_gravity",
    "split_events", "target_from_deposits", "score", "apply_parameters", "law_coordinates",
    "scene_evaluator", "latin_hypercube", "calibrate", "sensitivity_table", "sensitivity_svg",
]

#: Checkpoints of Eq. 4.21 (thesis: n = 1000).
CHECKPOINTS = 1000
#: The three distributions compared by epsilon.
EPSILON_CRITERIA = ("rbsd", "runout", "cumulative_volume")
#: Every error of an evaluation (the three epsilons, then the deposit's centre of gravity, m,
#: and the relative error of the number of fragments).
CRITERIA = EPSILON_CRITERIA + ("cog_m", "fragments_rel")
DEFAULT_WEIGHTS = {"rbsd": 1.0, "runout": 1.0, "cumulative_volume": 1.0, "cog_m": 0.0,
                   "fragments_rel": 0.0}

#: How :func:`score` combines the errors into the objective.
COMBINE = ("sum", "product", "log")
#: How the search refines after the Latin hypercube (``SearchSettings.refine``).
REFINE = ("cmaes", "compass")
#: Where a CMA-ES restart starts (``SearchSettings.restart_from``).
RESTART_FROM = ("best", "lhs")
#: Errors below these count as these in the ``"log"`` objective (epsilons; m; fraction).
LOG_FLOORS = {"rbsd": 1e-5, "runout": 1e-5, "cumulative_volume": 1e-5, "cog_m": 0.01,
              "fragments_rel": 0.01}

#: Names of the Material fields: a searched parameter of one of these names applies to the
#: default material and to every land-cover material.
MATERIAL_FIELDS = frozenset(f.name for f in dataclasses.fields(Material))
_PARAM_FIELDS = {f.name for f in dataclasses.fields(SimulationParams)} - {
    "materials", "default_material"}

Curve = tuple  # (x: ndarray (m,), y: ndarray (m,)), x strictly increasing


# --------------------------------------------------------------------------------------------
# epsilon and the distributions
# --------------------------------------------------------------------------------------------
def epsilon(observed: Curve, expected: Curve, n: int = CHECKPOINTS) -> float:
    """Thesis Eq. 4.21 between two piecewise-linear curves on ``n`` checkpoints.

    Parameters
    ----------
    observed, expected : (x, y) pairs of 1-D float arrays
        O (simulation) and E (field / target); x strictly increasing.
    n : int
        Checkpoints, evenly spaced from min(x_O[0], x_E[0]) to max(x_O[-1], x_E[-1]).

    Returns
    -------
    float
        ``sum((O_i - E_i)^2 / E_i) / n`` over the checkpoints with E_i > 0.
    """
    xo, yo = (np.asarray(a, dtype=np.float64) for a in observed)
    xe, ye = (np.asarray(a, dtype=np.float64) for a in expected)
    if n < 1:
        raise ParameterError(f"epsilon needs n >= 1 checkpoints, got {n}")
    if len(xo) == 0 or len(xe) == 0:
        raise ParameterError("epsilon needs two non-empty distributions")
    lo, hi = min(xo[0], xe[0]), max(xo[-1], xe[-1])
    checkpoints = np.linspace(lo, hi, n)
    o = np.interp(checkpoints, xo, yo)
    e = np.interp(checkpoints, xe, ye)
    keep = e > 0
    return float(np.sum((o[keep] - e[keep]) ** 2 / e[keep]) / n)


def ecdf_curve(values, weights=None) -> Curve:
    """Cumulative percentage (0-100] of ``weights`` (default: counts) at values <= x.

    Points at the sorted distinct values; ties take the cumulative value after the last of
    them. Returns (x, y) float64 arrays.
    """
    v = np.asarray(values, dtype=np.float64)
    if v.size == 0:
        raise ParameterError("a distribution needs at least one fragment")
    w = np.ones_like(v) if weights is None else np.asarray(weights, dtype=np.float64)
    order = np.argsort(v, kind="stable")
    v, w = v[order], w[order]
    cum = np.cumsum(w)
    total = cum[-1]
    if not total > 0:
        raise ParameterError("a distribution needs a positive total weight")
    last = np.r_[v[1:] != v[:-1], True]  # the last row of each run of equal values
    return v[last], 100.0 * cum[last] / total


def deposit_distributions(volume, runout) -> dict:
    """The three distributions of one deposit.

    Parameters
    ----------
    volume : array_like (m,)
        Fragment volumes, m3 (> 0).
    runout : array_like (m,)
        Horizontal distance of each fragment from the release point, m.

    Returns
    -------
    dict
        ``rbsd``: (log10 V [log10 m3], % of fragments with volume <= V);
        ``runout``: (r [m], % of fragments with runout <= r);
        ``cumulative_volume``: (r [m], % of the deposited volume with runout <= r).
    """
    volume = np.asarray(volume, dtype=np.float64)
    runout = np.asarray(runout, dtype=np.float64)
    if np.any(volume <= 0):
        raise ParameterError("fragment volumes must be > 0 m3")
    return {"rbsd": ecdf_curve(np.log10(volume)), "runout": ecdf_curve(runout),
            "cumulative_volume": ecdf_curve(runout, volume)}


def mean_curve(curves: Sequence[Curve], n: int = CHECKPOINTS) -> Curve:
    """Mean of several curves: each interpolated on ``n`` points spanning all of them.

    One curve is returned as it is.
    """
    curves = list(curves)
    if not curves:
        raise ParameterError("mean_curve needs at least one curve")
    if len(curves) == 1:
        x, y = curves[0]
        return np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    lo = min(float(c[0][0]) for c in curves)
    hi = max(float(c[0][-1]) for c in curves)
    if hi <= lo:
        return np.array([lo]), np.array([float(np.mean([c[1][-1] for c in curves]))])
    grid = np.linspace(lo, hi, n)
    total = np.zeros(n)
    for x, y in curves:
        total += np.interp(grid, x, y)
    return grid, total / len(curves)


def centre_of_gravity(x, y, volume) -> tuple[float, float]:
    """Volume-weighted centre (x, y) of a deposit, m."""
    v = np.asarray(volume, dtype=np.float64)
    w = v / v.sum()
    return float(np.sum(w * np.asarray(x))), float(np.sum(w * np.asarray(y)))


def split_events(deposits: np.ndarray) -> list[np.ndarray]:
    """Deposit rows (simulator DEPOSIT_DTYPE) split per release (one event each), in order."""
    if len(deposits) == 0:
        return []
    rel = deposits["release"]
    order = np.argsort(rel, kind="stable")
    d = deposits[order]
    cuts = np.flatnonzero(np.diff(d["release"])) + 1
    return np.split(d, cuts)


@dataclass
class Target:
    """What a calibration reproduces: the mean distributions of one or more deposits.

    ``curves``: {criterion: (x, y)}, ``cog``: (x, y) m, ``fragments``: mean fragments per
    event, ``n_events``: number of deposits averaged (1 for a field deposit).
    """

    curves: dict
    cog: tuple
    fragments: float
    n_events: int = 1
    description: str = ""

    def to_json(self) -> dict:
        return {"curves": {k: [np.asarray(c[0]).tolist(), np.asarray(c[1]).tolist()]
                           for k, c in self.curves.items()},
                "cog": [float(self.cog[0]), float(self.cog[1])],
                "fragments": float(self.fragments), "n_events": int(self.n_events),
                "description": self.description}

    @classmethod
    def from_json(cls, d: dict) -> Target:
        try:
            curves = {k: (np.asarray(d["curves"][k][0], dtype=np.float64),
                          np.asarray(d["curves"][k][1], dtype=np.float64))
                      for k in EPSILON_CRITERIA}
            return cls(curves=curves, cog=(float(d["cog"][0]), float(d["cog"][1])),
                       fragments=float(d["fragments"]), n_events=int(d.get("n_events", 1)),
                       description=str(d.get("description", "")))
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            raise ParameterError(f"a calibration target needs curves {EPSILON_CRITERIA}, cog "
                                 f"and fragments: {exc!r}") from None

    @classmethod
    def from_fragments(cls, x, y, volume, release_point, description="") -> Target:
        """A field deposit: fragment positions (m), volumes (m3), the release point (m)."""
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        runout = np.hypot(x - release_point[0], y - release_point[1])
        return cls(curves=deposit_distributions(volume, runout),
                   cog=centre_of_gravity(x, y, volume), fragments=float(len(x)), n_events=1,
                   description=description)


def _summarise(events: list[np.ndarray], n: int) -> Target:
    if not events:
        raise ParameterError("no deposits to summarise")
    per = [deposit_distributions(e["volume"], e["runout"]) for e in events]
    curves = {k: mean_curve([p[k] for p in per], n) for k in EPSILON_CRITERIA}
    allrows = np.concatenate(events)
    return Target(curves=curves, cog=centre_of_gravity(allrows["x"], allrows["y"],
                                                       allrows["volume"]),
                  fragments=float(len(allrows)) / len(events), n_events=len(events))


def target_from_deposits(deposits: np.ndarray, n: int = CHECKPOINTS, description="") -> Target:
    """The mean target of simulated events (deposit rows, one event per release)."""
    t = _summarise(split_events(deposits), n)
    t.description = description
    return t


def score(deposits: np.ndarray, target: Target, weights: dict | None = None,
          n: int = CHECKPOINTS, n_events: int | None = None, combine: str = "sum") -> dict:
    """Errors of simulated events (deposit rows, one event per release) against ``target``.

    Returns {rbsd, runout, cumulative_volume (the epsilons), cog_m (m), fragments_rel,
    objective, fragments (mean per event)}. The objective (thesis 4.3 compares both): with
    ``combine="sum"`` the weighted sum of the errors (default weights: the three epsilons);
    with ``"product"`` the product of the weighted errors with a non-zero weight; with
    ``"log"`` the weighted sum of ``log10(error + floor)`` (floors :data:`LOG_FLOORS`): like the
    product it weighs a halving of any error alike, whatever its scale, but an error at its
    floor (for example a fragment count right to 1 %) cannot buy off the others.
    ``n_events`` counts releases that left no deposit.
    """
    events = split_events(deposits)
    sim = _summarise(events, n)
    if n_events is not None and n_events > len(events):
        sim.fragments = float(len(deposits)) / n_events
    out = {k: epsilon(sim.curves[k], target.curves[k], n) for k in EPSILON_CRITERIA}
    out["cog_m"] = float(math.hypot(sim.cog[0] - target.cog[0], sim.cog[1] - target.cog[1]))
    out["fragments_rel"] = float(abs(sim.fragments - target.fragments) / target.fragments)
    w = dict(DEFAULT_WEIGHTS, **(weights or {}))
    if combine == "sum":
        out["objective"] = float(sum(w[k] * out[k] for k in CRITERIA))
    elif combine == "product":
        out["objective"] = float(np.prod([w[k] * out[k] for k in CRITERIA if w[k]]))
    elif combine == "log":
        out["objective"] = float(sum(w[k] * math.log10(out[k] + LOG_FLOORS[k])
                                     for k in CRITERIA if w[k]))
    else:
        raise ParameterError(f"combine must be one of {COMBINE}, got {combine!r}")
    out["fragments"] = sim.fragments
    return out


# --------------------------------------------------------------------------------------------
# Parameter sets on a scene
# --------------------------------------------------------------------------------------------
def apply_parameters(params: SimulationParams, values: dict) -> SimulationParams:
    """A copy of ``params`` with ``values`` set (Material fields on every material)."""
    mat = {k: float(v) for k, v in values.items() if k in MATERIAL_FIELDS}
    top = {k: v for k, v in values.items() if k in _PARAM_FIELDS}
    unknown = set(values) - set(mat) - set(top)
    if unknown:
        raise ParameterError(f"unknown calibration parameters {sorted(unknown)}: use Material "
                             f"or SimulationParams field names")
    return dataclasses.replace(
        params, default_material=dataclasses.replace(params.default_material, **mat),
        materials={k: dataclasses.replace(m, **mat) for k, m in params.materials.items()},
        **top)


def scene_evaluator(scene, target: Target, *, repetitions: int, seed: int,
                    weights: dict | None = None, n: int = CHECKPOINTS,
                    fragmentation: bool = True, combine: str = "sum") -> Callable[[dict], dict]:
    """``evaluate(values) -> errors``: the scene run with ``values`` over ``repetitions``
    events (releases 0..repetitions-1 of ``seed``: every parameter set sees the same random
    streams) and scored against ``target``."""
    from simulator.core import simulate

    def evaluate(values: dict) -> dict:
        # calibration scores the full simulation: every fragment flown (docs/adr/0010)
        params = dataclasses.replace(apply_parameters(scene.params, values), tracking="full")
        res = simulate(scene.terrain, scene.releases, params, fences=scene.fences,
                       control_lines=scene.control_lines, fragmentation=fragmentation,
                       seed=seed, release_start=0, n_releases=repetitions)
        return score(res.deposits, target, weights, n, n_events=repetitions, combine=combine)

    return evaluate


# --------------------------------------------------------------------------------------------
# The search
# --------------------------------------------------------------------------------------------
def latin_hypercube(n: int, d: int, seed: int) -> np.ndarray:
    """``n`` points in [0, 1)^d, exactly one in each of the ``n`` strata of every dimension.

    Deterministic given ``seed`` (numpy's PCG64).
    """
    if n < 1 or d < 1:
        raise ParameterError(f"a Latin hypercube needs n >= 1 and d >= 1, got {n}, {d}")
    rng = np.random.default_rng(seed)
    u = rng.random((n, d))
    out = np.empty((n, d))
    for j in range(d):
        out[:, j] = (rng.permutation(n) + u[:, j]) / n
    return out


#: Coordinates of the fragmentation laws a search may use instead of a1, b2 and q2 (thesis
#: Eq. 4.14-4.16: N_a = a1 Ek_n^a2, b = b1 r + b2, q = q1 r + q2), each with its partner:
#: ``log10_na_ref`` = log10 N_a (m2) at Ek_n = ``ek_ref`` (J), with a2; ``b_ref`` and ``q_ref``
#: = b and q at r = ``r_ref``, with b1 and q1. The fragment count goes as (V q / V_min)^D_f
#: with D_f = 3 + ln(1 - q) / ln(b): it is b, q and r at the impacts that matter, which the
#: pairs set only jointly (the thesis's "b1, b2 and q1, q2 define a line"). In a1, b2, q2 the
#: good sets lie in narrow diagonal valleys; in these coordinates the valleys are along the
#: axes, which a search learns in a few batches.
LAW_COORDINATES = {"log10_na_ref": ("a1", "a2"), "b_ref": ("b2", "b1"), "q_ref": ("q2", "q1")}
#: Default references: r in the middle of the ratios that break with the article's laws
#: (break_ratio 0.3 to ~0.7, where D_f > 0), and the normal energy of a 1 m3 block (2,700 kg)
#: hitting at 8.6 m/s.
DEFAULT_REFERENCES = {"r_ref": 0.5, "ek_ref": 1.0e5}


def law_coordinates(values: dict, references: dict | None = None) -> dict:
    """``values`` (a1, b2, q2 and their partners) in the law coordinates (the inverse of
    :meth:`ParameterSpace.values`): a1 -> log10_na_ref, b2 -> b_ref, q2 -> q_ref."""
    ref = {**DEFAULT_REFERENCES, **(references or {})}
    out = dict(values)
    if "a1" in out:
        out["log10_na_ref"] = math.log10(out.pop("a1")) + out["a2"] * math.log10(ref["ek_ref"])
    if "b2" in out:
        out["b_ref"] = out.pop("b2") + out["b1"] * ref["r_ref"]
    if "q2" in out:
        out["q_ref"] = out.pop("q2") + out["q1"] * ref["r_ref"]
    return out


class ParameterSpace:
    """Named ranges ``{name: (low, high)}``, sorted by name (JSON objects keep no order).

    Names are :class:`simulator.Material` fields, scalar :class:`SimulationParams` fields or
    the law coordinates of :data:`LAW_COORDINATES` (with their partner among the names), at
    ``references`` ({r_ref, ek_ref (J)}, defaults :data:`DEFAULT_REFERENCES`).
    :meth:`values` always gives simulator parameters (a1, b2, q2, not the coordinates).
    """

    def __init__(self, ranges: dict, references: dict | None = None):
        if not ranges:
            raise ParameterError("a calibration needs at least one parameter range")
        self.names = sorted(ranges)
        lo, hi = [], []
        for k in self.names:
            try:
                a, b = (float(v) for v in ranges[k])
            except (TypeError, ValueError):
                raise ParameterError(f"range of {k} must be [low, high], got "
                                     f"{ranges[k]!r}") from None
            if not (math.isfinite(a) and math.isfinite(b) and a < b):
                raise ParameterError(f"range of {k} must have low < high, got [{a}, {b}]")
            lo.append(a)
            hi.append(b)
        bad = set(self.names) - MATERIAL_FIELDS - _PARAM_FIELDS - set(LAW_COORDINATES)
        if bad:
            raise ParameterError(f"unknown calibration parameters {sorted(bad)}")
        for name, (replaces, partner) in LAW_COORDINATES.items():
            if name in self.names and (replaces in self.names or partner not in self.names):
                raise ParameterError(f"{name} replaces {replaces} and needs {partner} among the "
                                     f"calibrated parameters")
        unknown = set(references or {}) - set(DEFAULT_REFERENCES)
        if unknown:
            raise ParameterError(f"unknown references {sorted(unknown)}: "
                                 f"{sorted(DEFAULT_REFERENCES)}")
        self.references = {**DEFAULT_REFERENCES,
                           **{k: float(v) for k, v in (references or {}).items()}}
        if not (0.0 < self.references["r_ref"] < 1.0 and self.references["ek_ref"] > 0.0):
            raise ParameterError(f"references need 0 < r_ref < 1 and ek_ref > 0 J, got "
                                 f"{self.references}")
        self.low, self.high = np.array(lo), np.array(hi)

    @property
    def dim(self) -> int:
        return len(self.names)

    def coordinates(self, unit) -> dict:
        """The search coordinates ({name: float}) of a point of the unit cube."""
        u = np.asarray(unit, dtype=np.float64)
        v = self.low + u * (self.high - self.low)
        return {k: float(x) for k, x in zip(self.names, v, strict=True)}

    def values(self, unit) -> dict:
        """Simulator parameters ({name: float}) of a point of the unit cube."""
        v = self.coordinates(unit)
        ref = self.references
        if "log10_na_ref" in v:
            v["a1"] = 10.0 ** (v.pop("log10_na_ref") - v["a2"] * math.log10(ref["ek_ref"]))
        if "b_ref" in v:
            v["b2"] = v.pop("b_ref") - v["b1"] * ref["r_ref"]
        if "q_ref" in v:
            v["q2"] = v.pop("q_ref") - v["q1"] * ref["r_ref"]
        return v

    def coordinates_of(self, values: dict) -> dict:
        """The search coordinates ({name: float}) of simulator parameters ``values``."""
        law = law_coordinates(values, self.references)
        return {k: float(law[k] if k in LAW_COORDINATES else values[k]) for k in self.names}

    def unit(self, values: dict) -> np.ndarray:
        """The unit-cube point of simulator parameters ``values``."""
        c = self.coordinates_of(values)
        v = np.array([c[k] for k in self.names])
        return (v - self.low) / (self.high - self.low)

    def at_edges(self, values: dict, tolerance: float = 0.01) -> dict:
        """{name: "low" | "high"} of the coordinates of ``values`` (simulator parameters)
        within ``tolerance`` (a fraction of the range) of an end of their range. A best set
        there says the objective may go on falling outside the box: widen that range and
        search again (the searched ranges are a choice, not a property of the site)."""
        u = self.unit(values)
        return {k: ("low" if x <= tolerance else "high")
                for k, x in zip(self.names, u, strict=True)
                if x <= tolerance or x >= 1.0 - tolerance}

    def to_json(self) -> dict:
        return {k: [float(a), float(b)] for k, a, b in zip(self.names, self.low, self.high,
                                                             strict=True)}


@dataclass(frozen=True)
class SearchSettings:
    """How the search spends its evaluations.

    n_lhs : Latin-hypercube sets (one batch).
    refine : ``"cmaes"`` (default): batches of a seeded CMA-ES (Hansen's (mu/mu_w, lambda)
        evolution strategy: it learns the correlated, narrow valleys of the fragmentation
        parameters, b1-b2, q1-q2, a1-a2) started at the best Latin-hypercube set; or
        ``"compass"``: +- step along every axis of the best set, step halved after a batch
        without improvement.
    refine_batches : refinement batches (generations) after the Latin hypercube.
    polish_batches : compass batches after a CMA-ES refinement, from its best set (0: none).
    restarts : CMA-ES restarts (IPOP, Auger & Hansen 2005): when a strategy has converged
        (see ``min_step``) or has not improved its own best set for ``stall_batches`` batches
        (0: no stall test), a new one starts with ``initial_step`` and twice the population;
        the batches of all of them count in ``refine_batches``.
    restart_from : where a restart starts: ``"best"`` (default), the best set so far (it digs
        the basin found); ``"lhs"``, the best Latin-hypercube set not started from yet (the
        2nd, the 3rd, ...: another basin, as IPOP's random restarts but from sets of known
        merit; the best set of all is kept and polished whichever strategy found it).
    population : sets per CMA-ES batch (0: 4 + 3 ln dim, at least 8).
    initial_step, min_step : initial step (compass) or sigma (CMA-ES) as a fraction of each
        range; the refinement stops when the step (compass) or sigma times the largest axis
        of the search ellipsoid (CMA-ES) is below ``min_step``.
    sensitivity_points : values per parameter of the one-at-a-time sensitivity (0: none),
        evenly spread over ``sensitivity_span`` (fraction of the range) centred on the best
        value and clipped to the range.
    seed : the Latin hypercube's seed.
    """

    n_lhs: int = 20
    refine: str = "cmaes"
    refine_batches: int = 6
    population: int = 0
    polish_batches: int = 0
    restarts: int = 0
    restart_from: str = "best"
    stall_batches: int = 0
    initial_step: float = 0.25
    min_step: float = 0.02
    sensitivity_points: int = 5
    sensitivity_span: float = 1.0
    seed: int = 0

    def __post_init__(self):
        if self.n_lhs < 1:
            raise ParameterError(f"n_lhs must be >= 1, got {self.n_lhs}")
        if self.refine not in REFINE:
            raise ParameterError(f"refine must be one of {REFINE}, got {self.refine!r}")
        if self.restart_from not in RESTART_FROM:
            raise ParameterError(f"restart_from must be one of {RESTART_FROM}, got "
                                 f"{self.restart_from!r}")
        if self.population < 0 or self.population == 1:
            raise ParameterError(f"population must be 0 (automatic) or >= 2, got "
                                 f"{self.population}")
        if min(self.refine_batches, self.sensitivity_points, self.polish_batches,
               self.restarts, self.stall_batches) < 0:
            raise ParameterError("refine_batches, polish_batches, restarts, stall_batches and "
                                 "sensitivity_points must be >= 0")
        if not 0 < self.min_step <= self.initial_step <= 1:
            raise ParameterError("need 0 < min_step <= initial_step <= 1 (fractions of ranges)")
        if not 0 < self.sensitivity_span <= 1:
            raise ParameterError("sensitivity_span must be in (0, 1]")

    @classmethod
    def from_json(cls, d: dict | None) -> SearchSettings:
        names = {f.name for f in dataclasses.fields(cls)}
        d = dict(d or {})
        unknown = set(d) - names
        if unknown:
            raise ParameterError(f"unknown search settings {sorted(unknown)}")
        return cls(**d)


@dataclass
class Batch:
    """The next sets to evaluate: ``stage`` (lhs, refine, sensitivity), ``batch`` number and
    unit-cube points (k, dim)."""

    stage: str
    batch: int
    points: list = field(default_factory=list)


def _objective(h) -> float:
    o = h.get("objective")
    return float(o) if o is not None and math.isfinite(float(o)) else math.inf


class _CMAES:
    """A minimal (mu/mu_w, lambda)-CMA-ES in the unit cube (Hansen 2016, "The CMA evolution
    strategy: a tutorial", default constants). Candidates are clipped into the cube and the
    clipped points are what it learns from. Generation g samples from the stream
    (seed, 7919, g), so replaying the same objectives gives the same state bit for bit."""

    def __init__(self, dim, mean, sigma, population, seed):
        n = dim
        self.n, self.seed, self.g = n, int(seed), 0
        self.lam = population or max(8, 4 + int(3 * math.log(n)))
        self.mu = self.lam // 2
        w = math.log(self.mu + 0.5) - np.log(np.arange(1, self.mu + 1))
        self.w = w / w.sum()
        self.mueff = 1.0 / float(np.sum(self.w ** 2))
        me = self.mueff
        self.cc = (4 + me / n) / (n + 4 + 2 * me / n)
        self.cs = (me + 2) / (n + me + 5)
        self.c1 = 2 / ((n + 1.3) ** 2 + me)
        self.cmu = min(1 - self.c1, 2 * (me - 2 + 1 / me) / ((n + 2) ** 2 + me))
        self.damps = 1 + 2 * max(0.0, math.sqrt((me - 1) / (n + 1)) - 1) + self.cs
        self.chin = math.sqrt(n) * (1 - 1 / (4 * n) + 1 / (21 * n * n))
        self.mean = np.asarray(mean, dtype=np.float64).copy()
        self.sigma = float(sigma)
        self.C = np.eye(n)
        self.pc = np.zeros(n)
        self.ps = np.zeros(n)

    def _eig(self):
        self.C = (self.C + self.C.T) / 2
        d2, B = np.linalg.eigh(self.C)
        return B, np.sqrt(np.maximum(d2, 1e-20))

    def spread(self) -> float:
        return self.sigma * float(self._eig()[1].max())

    def ask(self) -> list:
        B, D = self._eig()
        z = np.random.default_rng([self.seed, 7919, self.g]).standard_normal((self.lam, self.n))
        x = self.mean + self.sigma * (z * D) @ B.T
        return [np.clip(p, 0.0, 1.0) for p in x]

    def tell(self, points, objectives) -> None:
        n = self.n
        B, D = self._eig()
        order = sorted(range(len(points)), key=lambda i: (objectives[i], i))[: self.mu]
        mu = len(order)
        w = self.w[:mu] / self.w[:mu].sum()
        y = np.array([(points[i] - self.mean) / self.sigma for i in order])
        yw = w @ y
        self.mean = self.mean + self.sigma * yw
        invsqrt = B @ np.diag(1.0 / D) @ B.T
        self.ps = (1 - self.cs) * self.ps + math.sqrt(self.cs * (2 - self.cs) * self.mueff) \
            * (invsqrt @ yw)
        self.g += 1
        hsig = (np.linalg.norm(self.ps) / math.sqrt(1 - (1 - self.cs) ** (2 * self.g))
                / self.chin) < 1.4 + 2 / (n + 1)
        self.pc = (1 - self.cc) * self.pc + hsig * math.sqrt(
            self.cc * (2 - self.cc) * self.mueff) * yw
        rank_mu = (y.T * w) @ y
        self.C = ((1 - self.c1 - self.cmu) * self.C
                  + self.c1 * (np.outer(self.pc, self.pc)
                               + (1 - hsig) * self.cc * (2 - self.cc) * self.C)
                  + self.cmu * rank_mu)
        self.sigma *= math.exp((self.cs / self.damps)
                               * (np.linalg.norm(self.ps) / self.chin - 1))
        self.sigma = min(self.sigma, 1.0)


class SearchPlan:
    """The deterministic plan: ``next_batch(history)`` from the completed evaluations.

    ``history``: dicts {index, stage, batch, unit (list), objective (float or None for a failed
    evaluation)}, every evaluation proposed so far, completed.
    """

    def __init__(self, dim: int, settings: SearchSettings):
        self.dim = dim
        self.settings = settings

    def _replay(self, history):
        """(best evaluation, proposal of the next refinement batch or None, batches done)
        after the completed batches."""
        s = self.settings
        hist = sorted(history, key=lambda h: h["index"])
        lhs = sorted((h for h in hist if h["stage"] == "lhs"),
                     key=lambda h: (_objective(h), h["index"]))
        centre = lhs[0]
        starts = iter(lhs[1:])  # the starts of restarts with restart_from="lhs"
        refine = [h for h in hist if h["stage"] == "refine"]
        batches = sorted({h["batch"] for h in refine})
        members = {b: [h for h in refine if h["batch"] == b] for b in batches}
        if s.refine == "compass":
            return self._compass_replay(centre, members, batches, s.initial_step,
                                        s.refine_batches, base=0)
        cma_batches = [b for b in batches if b <= s.refine_batches]
        cma = _CMAES(self.dim, np.asarray(centre["unit"], dtype=np.float64), s.initial_step,
                     s.population, s.seed)
        restarts, stalled, own = 0, 0, _objective(centre)  # own: this strategy's best
        for b in cma_batches:
            rows = members[b]
            cma.tell([np.asarray(h["unit"]) for h in rows], [_objective(h) for h in rows])
            best = min(rows, key=lambda h: (_objective(h), h["index"]))
            if _objective(best) < _objective(centre):
                centre = best
            if _objective(best) < own:
                own, stalled = _objective(best), 0
            else:
                stalled += 1
            converged = cma.spread() < s.min_step or (s.stall_batches and
                                                      stalled >= s.stall_batches)
            if converged and restarts < s.restarts:
                # IPOP: a new strategy, twice the population, at the best set so far or at
                # the next Latin-hypercube set
                start = centre if s.restart_from == "best" else next(starts, centre)
                restarts, stalled, own = restarts + 1, 0, _objective(start)
                cma = _CMAES(self.dim, np.asarray(start["unit"], dtype=np.float64),
                             s.initial_step, 2 * cma.lam, s.seed + 104729 * restarts)
        if len(cma_batches) < s.refine_batches and cma.spread() >= s.min_step:
            return centre, cma.ask(), len(batches)
        # the polish: compass batches numbered after the CMA-ES ones, from its best set
        polish = [b for b in batches if b > s.refine_batches]
        step = min(s.initial_step, max(s.min_step, cma.spread()))
        return self._compass_replay(centre, members, polish, step, s.polish_batches,
                                    base=s.refine_batches)

    def _compass_replay(self, centre, members, batches, step, limit, *, base):
        """Compass batches ``batches`` (numbered from ``base`` + 1) from ``centre``."""
        s = self.settings
        for b in batches:
            best = min(members[b], key=lambda h: (_objective(h), h["index"]))
            if _objective(best) < _objective(centre):
                centre = best
            else:
                step /= 2.0
        proposal = None
        if len(batches) < limit and step >= s.min_step:
            proposal = self._compass(np.asarray(centre["unit"], dtype=np.float64), step)
        return centre, proposal, base + len(batches)

    def _compass(self, c, step):
        pts = []
        for j in range(self.dim):
            for sign in (1.0, -1.0):
                p = c.copy()
                p[j] = min(1.0, max(0.0, p[j] + sign * step))
                if p[j] != c[j] and not any(np.array_equal(p, q) for q in pts):
                    pts.append(p)
        return pts or None

    def best(self, history) -> dict:
        """The best evaluation of the search stages (the lowest objective, then the index)."""
        return self._replay(history)[0]

    def next_batch(self, history) -> Batch | None:
        s = self.settings
        if not any(h["stage"] == "lhs" for h in history):
            return Batch("lhs", 0, latin_hypercube(s.n_lhs, self.dim, s.seed).tolist())
        centre, proposal, done = self._replay(history)
        c = np.asarray(centre["unit"], dtype=np.float64)
        if proposal is not None:
            return Batch("refine", done + 1, [np.asarray(p).tolist() for p in proposal])
        if s.sensitivity_points and not any(h["stage"] == "sensitivity" for h in history):
            pts = []
            k = s.sensitivity_points
            for j in range(self.dim):
                lo = min(max(c[j] - s.sensitivity_span / 2, 0.0), 1.0 - s.sensitivity_span)
                for v in np.linspace(lo, lo + s.sensitivity_span, k):
                    p = c.copy()
                    p[j] = float(v)
                    pts.append(p.tolist())
            return Batch("sensitivity", 0, pts)
        return None


def sensitivity_table(space: ParameterSpace, history, best: dict) -> dict:
    """{name: {values, best, rbsd, runout, cumulative_volume, objective}} of the
    one-at-a-time evaluations (and the best set itself), sorted by value."""
    c = np.asarray(best["unit"], dtype=np.float64)
    sens = [h for h in history if h["stage"] == "sensitivity"]
    out = {}
    for j, name in enumerate(space.names):
        rows = [best] + [h for h in sens
                         if np.all(np.delete(np.asarray(h["unit"]), j) == np.delete(c, j))
                         and h["unit"][j] != c[j]]
        rows.sort(key=lambda h: h["unit"][j])
        entry = {"values": [space.coordinates(h["unit"])[name] for h in rows],
                 "best": space.coordinates(c)[name]}
        for k in EPSILON_CRITERIA + ("objective",):
            entry[k] = [None if (h.get("epsilons") or {}).get(k) is None
                        else float(h["epsilons"][k]) for h in rows]
        out[name] = entry
    return out


def calibrate(evaluate: Callable[[dict], dict], ranges: dict, settings: SearchSettings,
              progress: Callable[[int, dict], None] | None = None,
              references: dict | None = None) -> dict:
    """Run the whole search in this process.

    ``evaluate(values) -> errors`` (as :func:`scene_evaluator`'s; must contain
    ``objective``); ``ranges`` and ``references`` as :class:`ParameterSpace`'s. Returns
    {best_parameters (simulator parameters), best_epsilons, n_evaluations, wall_time_s,
    history, sensitivity (in the search coordinates), ranges}.
    """
    space = ParameterSpace(ranges, references)
    plan = SearchPlan(space.dim, settings)
    history: list[dict] = []
    t0 = time.perf_counter()
    while (batch := plan.next_batch(history)) is not None:
        for u in batch.points:
            values = space.values(u)
            try:
                errs = evaluate(values)
                obj = errs["objective"]
            except ParameterError as exc:
                errs, obj = {"error": str(exc)}, None
            h = dict(index=len(history), stage=batch.stage, batch=batch.batch, unit=list(u),
                     parameters=values, epsilons=errs, objective=obj)
            history.append(h)
            if progress is not None:
                progress(len(history), h)
    best = plan.best(history)
    return dict(best_parameters=space.values(best["unit"]), best_epsilons=best["epsilons"],
                best_index=best["index"], n_evaluations=len(history),
                wall_time_s=time.perf_counter() - t0, history=history,
                sensitivity=sensitivity_table(space, history, best), ranges=space.to_json())


# --------------------------------------------------------------------------------------------
# The sensitivity plot (inline SVG, simulator.plots)
# --------------------------------------------------------------------------------------------
_COLOURS = {"rbsd": "#1f77b4", "runout": "#d62728", "cumulative_volume": "#2ca02c"}
_LABELS = {"rbsd": "RBSD", "runout": "runout", "cumulative_volume": "cum. volume"}


def sensitivity_svg(sensitivity: dict, *, columns: int = 5, panel_w: int = 190,
                    panel_h: int = 150) -> str:
    """Small multiples (thesis Fig. 5.15): per parameter, the three epsilons (log scale, one
    range for all panels) against its value, the best value dashed. Returns an ``<svg>``
    string; the line of criterion ``k`` of parameter ``name`` is the group
    ``epsilon-<k>-<name>``, the best value's marker ``best-<name>``. Sizes in px."""
    names = list(sensitivity)
    if not names:
        return plots.figure_svg([])
    vals = [v for s in sensitivity.values() for k in EPSILON_CRITERIA for v in s[k]
            if v is not None and v > 0]
    ymin = math.floor(math.log10(min(vals))) if vals else -3
    ymax = math.ceil(math.log10(max(vals))) if vals else 0
    if ymax <= ymin:
        ymax = ymin + 1
    floor = 10.0 ** ymin  # an epsilon of 0 is drawn on the axis
    panels = []
    for name in names:
        s = sensitivity[name]
        series = []
        for k in EPSILON_CRITERIA:
            pts = [(x, max(e, floor)) for x, e in zip(s["values"], s[k], strict=True)
                   if e is not None]
            if pts:
                series.append(plots.Series([x for x, _ in pts], [e for _, e in pts],
                                           gid=f"epsilon-{k}-{name}", color=_COLOURS[k],
                                           marker="o", marker_size=3.0))
        panels.append(plots.Panel(series, title=name, log_y=True,
                                  y_limits=(10.0 ** ymin, 10.0 ** ymax),
                                  vlines=[(s["best"], f"best-{name}")]))
    legend = [(_COLOURS[k], f"epsilon {_LABELS[k]}", "-") for k in EPSILON_CRITERIA]
    legend.append(("#555555", "best set", "--"))
    return plots.figure_svg(panels, columns=columns, panel_size=(panel_w / 100, panel_h / 100),
                            legend=legend,
                            description="Sensitivity of the epsilons to each parameter")
