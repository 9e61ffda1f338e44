"""The search of a calibration: a seeded Latin hypercube, CMA-ES or compass refinement, a
one-at-a-time sensitivity batch (``SearchPlan``, a pure function of its settings and the
completed evaluations), the parameter space with its law coordinates, and ``calibrate``
(the whole search in one process).

Pure (NumPy only, no Django); see ``simulator.calibration`` for the whole method.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from simulator.calibration.objective import EPSILON_CRITERIA, is_parameter, split_parameter
from simulator.errors import ParameterError

#: How the search refines after the Latin hypercube (``SearchSettings.refine``).
REFINE = ("cmaes", "compass")
#: Where a CMA-ES restart starts (``SearchSettings.restart_from``).
RESTART_FROM = ("best", "lhs")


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

    Names are :class:`simulator.Material` fields (``field@code``: for land-cover class
    ``code`` only), scalar :class:`SimulationParams` fields or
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
        for k in self.names:
            split_parameter(k)  # a bad field@class names what is wrong with it
        bad = {k for k in self.names if not is_parameter(k)} - set(LAW_COORDINATES)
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
