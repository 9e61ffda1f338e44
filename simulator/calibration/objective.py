"""The objective of a calibration: a deposit's distributions, epsilon (thesis Eq. 4.21), the
target and the score of a simulated deposit; parameter sets applied to a scene.

Pure (NumPy only, no Django); see ``simulator.calibration`` for the whole method.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from simulator.calibration.distribution import crps_ensemble, ks_distance
from simulator.errors import ParameterError
from simulator.params import Material, SimulationParams

#: Checkpoints of Eq. 4.21 (thesis: n = 1000).
CHECKPOINTS = 1000
#: The three distributions compared by epsilon.
EPSILON_CRITERIA = ("rbsd", "runout", "cumulative_volume")
#: The errors by distribution of a target with measured stops per block
#: (``Target.block_runouts``): ``ks``, the KS distance between the simulated runouts (all
#: events) and the measured ones; ``crps_m``, the CRPS (m) of each block's simulated runouts
#: (over the events) against its measured runout, averaged over the blocks
#: (``simulator.calibration.distribution``); ``p50_rel``, the relative error of the median of
#: all simulated runouts, ``|p50_sim / p50_obs - 1|``; ``spread_log``, the log ratio of the
#: spreads, ``|ln((p90 - p10)_sim / (p90 - p10)_obs)|`` (0 when equal; ln 1.25 = 0.223 at a
#: ratio of 1.25 or 0.8).
DISTRIBUTION_CRITERIA = ("ks", "crps_m", "p50_rel", "spread_log")
#: Every error of an evaluation (the three epsilons, then the deposit's centre of gravity, m,
#: the relative error of the number of fragments, then the errors by distribution).
CRITERIA = EPSILON_CRITERIA + ("cog_m", "fragments_rel") + DISTRIBUTION_CRITERIA
DEFAULT_WEIGHTS = {"rbsd": 1.0, "runout": 1.0, "cumulative_volume": 1.0, "cog_m": 0.0,
                   "fragments_rel": 0.0, "ks": 0.0, "crps_m": 0.0, "p50_rel": 0.0,
                   "spread_log": 0.0}

#: How :func:`score` combines the errors into the objective.
COMBINE = ("sum", "product", "log")
#: Errors below these count as these in the ``"log"`` objective (epsilons; m; fraction).
LOG_FLOORS = {"rbsd": 1e-5, "runout": 1e-5, "cumulative_volume": 1e-5, "cog_m": 0.01,
              "fragments_rel": 0.01, "ks": 1e-3, "crps_m": 0.01, "p50_rel": 1e-3,
              "spread_log": 1e-3}

#: Names of the Material fields: a searched parameter of one of these names applies to the
#: default material and to every land-cover material; ``field@code`` (``rolling_friction@2``)
#: to the material of land-cover class ``code`` only (:func:`split_parameter`).
MATERIAL_FIELDS = frozenset(f.name for f in dataclasses.fields(Material))
#: Separates a Material field from the land-cover class it is searched for.
CLASS_SEPARATOR = "@"
#: Names of the scalar SimulationParams fields a calibration may set.
PARAM_FIELDS = {f.name for f in dataclasses.fields(SimulationParams)} - {
    "materials", "default_material"}

Curve = tuple  # (x: ndarray (m,), y: ndarray (m,)), x strictly increasing


def split_parameter(name: str) -> tuple[str, int | None]:
    """(field, land-cover class or None) of a calibration parameter name: ``"kna"`` ->
    ("kna", None); ``"rolling_friction@2"`` -> ("rolling_friction", 2)."""
    field_name, sep, code = str(name).partition(CLASS_SEPARATOR)
    if not sep:
        return field_name, None
    if field_name not in MATERIAL_FIELDS:
        raise ParameterError(f"{name}: only Material fields can be searched per land-cover "
                             f"class, {field_name!r} is not one")
    try:
        return field_name, int(code)
    except ValueError:
        raise ParameterError(f"{name}: the land-cover class after {CLASS_SEPARATOR!r} must be an "
                             f"integer code") from None


def is_parameter(name: str) -> bool:
    """A Material field (for every material or ``@code`` for one class) or a scalar
    SimulationParams field."""
    try:
        field_name, code = split_parameter(name)
    except ParameterError:
        return False
    return field_name in MATERIAL_FIELDS or (code is None and field_name in PARAM_FIELDS)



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
    event, ``n_events``: number of deposits averaged (1 for a field deposit),
    ``block_runouts``: optional measured runout (m) of each released block, in the order of
    the releases' volumes (stop points of whole blocks, as at Authume): with it,
    :func:`score` gives the errors by distribution (:data:`DISTRIBUTION_CRITERIA`).
    """

    curves: dict
    cog: tuple
    fragments: float
    n_events: int = 1
    description: str = ""
    block_runouts: list | None = None

    def to_json(self) -> dict:
        return {"curves": {k: [np.asarray(c[0]).tolist(), np.asarray(c[1]).tolist()]
                           for k, c in self.curves.items()},
                "cog": [float(self.cog[0]), float(self.cog[1])],
                "fragments": float(self.fragments), "n_events": int(self.n_events),
                "description": self.description,
                **({} if self.block_runouts is None else
                   {"block_runouts": [float(v) for v in self.block_runouts]})}

    @classmethod
    def from_json(cls, d: dict) -> Target:
        try:
            curves = {k: (np.asarray(d["curves"][k][0], dtype=np.float64),
                          np.asarray(d["curves"][k][1], dtype=np.float64))
                      for k in EPSILON_CRITERIA}
            blocks = d.get("block_runouts")
            if blocks is not None:
                blocks = [float(v) for v in blocks]
                if not blocks or not all(math.isfinite(v) for v in blocks):
                    raise ValueError("block_runouts must be finite runouts (m)")
            return cls(curves=curves, cog=(float(d["cog"][0]), float(d["cog"][1])),
                       fragments=float(d["fragments"]), n_events=int(d.get("n_events", 1)),
                       description=str(d.get("description", "")), block_runouts=blocks)
        except (KeyError, IndexError, TypeError, ValueError) as exc:
            raise ParameterError(f"a calibration target needs curves {EPSILON_CRITERIA}, cog "
                                 f"and fragments (block_runouts optional: finite runouts, m): "
                                 f"{exc!r}") from None

    @classmethod
    def from_fragments(cls, x, y, volume, release_point, description="",
                       per_block: bool = False) -> Target:
        """A field deposit: fragment positions (m), volumes (m3), the release point (m).
        ``per_block``: the rows are the released blocks themselves, whole, in release order
        (their runouts become ``block_runouts``)."""
        x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
        runout = np.hypot(x - release_point[0], y - release_point[1])
        return cls(curves=deposit_distributions(volume, runout),
                   cog=centre_of_gravity(x, y, volume), fragments=float(len(x)), n_events=1,
                   description=description,
                   block_runouts=runout.tolist() if per_block else None)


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
    if target.block_runouts is not None:
        out.update(distribution_errors(deposits, target.block_runouts))
    elif any(w.get(k) for k in DISTRIBUTION_CRITERIA):
        raise ParameterError(f"the weights {list(DISTRIBUTION_CRITERIA)} need a target with "
                             f"measured runouts per block (Target.block_runouts)")
    used = [k for k in CRITERIA if k in out]
    if combine == "sum":          # criteria of weight 0 left out: 0 x inf would be NaN
        out["objective"] = float(sum(w[k] * out[k] for k in used if w[k]))
    elif combine == "product":
        out["objective"] = float(np.prod([w[k] * out[k] for k in used if w[k]]))
    elif combine == "log":
        out["objective"] = float(sum(w[k] * math.log10(out[k] + LOG_FLOORS[k])
                                     for k in used if w[k]))
    else:
        raise ParameterError(f"combine must be one of {COMBINE}, got {combine!r}")
    out["fragments"] = sim.fragments
    return out


def block_ensembles(deposits: np.ndarray, n_blocks: int) -> list[np.ndarray]:
    """Runouts (m) of each released block over the events: ``n_blocks`` arrays, block i =
    the rows with ``fragment == i`` (whole blocks: no fragmentation)."""
    if len(deposits) and np.any(deposits["generation"] != 0):
        raise ParameterError("errors per block need whole blocks (fragmentation off)")
    frag = deposits["fragment"]
    if len(deposits) and (frag.min() < 0 or frag.max() >= n_blocks):
        raise ParameterError(f"deposits name blocks outside 0..{n_blocks - 1}: the target's "
                             f"block_runouts must follow the releases' volumes")
    out = [deposits["runout"][frag == i] for i in range(n_blocks)]
    empty = [i for i, e in enumerate(out) if e.size == 0]
    if empty:
        raise ParameterError(f"no simulated stop of block(s) {empty[:5]}")
    return out


def distribution_errors(deposits: np.ndarray, block_runouts) -> dict:
    """{ks, crps_m, p50_rel, spread_log} of simulated whole blocks against their measured
    runouts (m), see :data:`DISTRIBUTION_CRITERIA`."""
    obs = np.asarray(block_runouts, dtype=np.float64)
    ens = block_ensembles(deposits, len(obs))
    sim = deposits["runout"]
    q_sim = np.percentile(sim, [10, 50, 90])
    q_obs = np.percentile(obs, [10, 50, 90])
    if not (q_obs[1] > 0.0 and q_obs[2] > q_obs[0]):
        raise ParameterError("the measured runouts need a median above 0 and a spread "
                             "(p90 > p10) for the errors by distribution")
    spread = q_sim[2] - q_sim[0]            # 0: every simulated stop alike, an infinite error
    return {"ks": ks_distance(sim, obs),
            "crps_m": float(np.mean([crps_ensemble(e, y) for e, y in zip(ens, obs,
                                                                          strict=True)])),
            "p50_rel": float(abs(q_sim[1] / q_obs[1] - 1.0)),
            "spread_log": (float(abs(np.log(spread / (q_obs[2] - q_obs[0]))))
                           if spread > 0.0 else math.inf)}


# --------------------------------------------------------------------------------------------
# Parameter sets on a scene
# --------------------------------------------------------------------------------------------
def apply_parameters(params: SimulationParams, values: dict) -> SimulationParams:
    """A copy of ``params`` with ``values`` set: Material fields on every material,
    ``field@code`` on the material of land-cover class ``code`` (a class without its own
    material gets a copy of the default material first), then SimulationParams scalars."""
    mat = {k: float(v) for k, v in values.items() if k in MATERIAL_FIELDS}
    top = {k: v for k, v in values.items() if k in PARAM_FIELDS}
    per_class: dict[int, dict] = {}
    for k, v in values.items():
        if CLASS_SEPARATOR in str(k):
            field_name, code = split_parameter(k)
            per_class.setdefault(code, {})[field_name] = float(v)
    unknown = set(values) - set(mat) - set(top) - {k for k in values if CLASS_SEPARATOR in str(k)}
    if unknown:
        raise ParameterError(f"unknown calibration parameters {sorted(unknown)}: use Material "
                             f"fields (field@class for one land-cover class) or SimulationParams "
                             f"field names")
    default = dataclasses.replace(params.default_material, **mat)
    materials = {k: dataclasses.replace(m, **mat) for k, m in params.materials.items()}
    for code, fields in per_class.items():
        materials[code] = dataclasses.replace(materials.get(code, default), **fields)
    return dataclasses.replace(params, default_material=default, materials=materials, **top)


def scene_evaluator(scene, target: Target, *, repetitions: int, seed: int,
                    weights: dict | None = None, n: int = CHECKPOINTS,
                    fragmentation: bool | None = None,
                    combine: str = "sum") -> Callable[[dict], dict]:
    """``evaluate(values) -> errors``: the scene run with ``values`` over ``repetitions``
    events (releases 0..repetitions-1 of ``seed``: every parameter set sees the same random
    streams) and scored against ``target``.

    The scene's ``run`` settings say how it is simulated and measured: ``fragmentation``
    (default True; the argument, when given, wins) and ``runout_from`` ([x, y], m): runouts
    measured from that point instead of each block's own release point, as a field data set
    measures them from its drop point (Authume P1: the centre of the four drop positions).
    """
    from simulator.core import simulate

    run = getattr(scene, "run", None) or {}
    if fragmentation is None:
        fragmentation = bool(run.get("fragmentation", True))
    origin = run.get("runout_from")
    if origin is not None:
        try:
            origin = (float(origin[0]), float(origin[1]))
        except (TypeError, ValueError, IndexError):
            raise ParameterError(f"run.runout_from must be [x, y] (m), got {origin!r}") from None

    def evaluate(values: dict) -> dict:
        # calibration scores the full simulation: every fragment flown (docs/adr/0010)
        params = dataclasses.replace(apply_parameters(scene.params, values), tracking="full")
        res = simulate(scene.terrain, scene.releases, params, fences=scene.fences,
                       control_lines=scene.control_lines, fragmentation=fragmentation,
                       seed=seed, release_start=0, n_releases=repetitions)
        deposits = res.deposits
        if origin is not None:
            deposits = deposits.copy()
            deposits["runout"] = np.hypot(deposits["x"] - origin[0], deposits["y"] - origin[1])
        return score(deposits, target, weights, n, n_events=repetitions, combine=combine)

    return evaluate
