"""The Authume P1 runouts judged by distribution (``authume-report``; docs/adr/0016).

For the field's n measured stops and each simulated configuration (every block dropped
``events`` times), all distances in m:

- **percentiles** p10 / p50 / p90 (``numpy.percentile``, linear), the field's with their
  distribution-free 95 % order-statistic intervals
  (:func:`simulator.calibration.distribution.quantile_interval`); the **spread** p90 - p10
  and its ratio sim / field; the median's relative error.
- **KS** distance between all simulated runouts and the field's, against the exact
  one-sample 95 % critical value for n (0.2076 at n = 41; the asymptotic 1.358 / sqrt(n) is
  0.2121): :func:`~simulator.calibration.distribution.ks_critical_value`.
- **CRPS** (m): per block, its simulated runouts over the events against its measured
  runout (fair estimator, unbiased), averaged over the blocks.
- **PIT** per block (randomised, seed 0): the 10-bin histogram, the share in the outer
  deciles (0.2 expected; a U shape, too narrow, raises it) with its Wilson 95 % interval.
- **lateral scatter**: the standard deviation (n - 1) of the stop points across the fall
  line, the mean direction from the release point to the FIELD stops (the same line for the
  simulation), sim and field and their ratio.
- **zones** (:mod:`simulator.authume_zones`: slope / bench / floor from the DEM): counts and
  shares, the field's with Wilson intervals at 1 - 0.05 / 3 each (:data:`ZONE_CONFIDENCE`,
  Bonferroni: the three shares together are covered with probability >= 95 %); whether each
  simulated share is inside the field's interval.
- epsilon of Eq. 4.21 on the runout curve (the thesis's measure; kept for comparison), with
  its noise floor for n stops (:func:`epsilon_noise`): the median and 90th percentile of
  epsilon between the simulation's runout curve and n runouts drawn from the simulation
  itself (what a perfect model scores against n field stops).

The verdicts (:data:`TARGETS`, :data:`CALIBRATED_TARGETS`): uncalibrated, the median within
+-15 %, the spread ratio in [0.67, 1.5], KS below its critical value, the lateral scatter
ratio in [0.5, 2]; calibrated, the median within +-10 %, the spread ratio in [0.8, 1.25],
KS <= 0.15, every zone share inside the field's interval.

A perfect model does not pass them every time: n field stops are a sample.
:func:`perfect_model` gives each target's pass rate (and all targets' together) when the
simulation IS the field's own distribution (a smoothed bootstrap of the field stops), at the
report's n field stops and m simulated stops: the rate a verdict is to be read against.
"""

from __future__ import annotations

from statistics import NormalDist

import numpy as np

from simulator import authume_zones as zones
from simulator import calibration as cal
from simulator.calibration import distribution as dist
from simulator.errors import ParameterError

__all__ = ["TARGETS", "CALIBRATED_TARGETS", "ZONE_CONFIDENCE", "field_summary", "run_metrics",
           "verdicts", "calibrated_verdicts", "percentiles", "perfect_model",
           "smoothing_bandwidth", "field_zone_labels", "exact_fit_rate",
           "shrunk_bootstrap"]

#: The uncalibrated targets: |p50 / field - 1| <= p50; spread ratio in ``spread``; KS below
#: its 95 % critical value; lateral scatter ratio in ``lateral``.
TARGETS = dict(p50=0.15, spread=(0.67, 1.5), ks="below the 95 % critical value",
               lateral=(0.5, 2.0))
#: The calibrated targets: median, spread ratio, KS, zone shares inside the field's intervals.
CALIBRATED_TARGETS = dict(p50=0.10, spread=(0.8, 1.25), ks=0.15,
                          zones="inside the field's 95 % intervals")
QUANTILES = (10, 50, 90)
#: The confidence of each zone share's Wilson interval: 1 - 0.05 / 3 (Bonferroni over the
#: three zones: all three intervals cover their true shares with probability >= 95 %).
ZONE_CONFIDENCE = 1.0 - 0.05 / 3
#: The normal quantile of each zone interval's upper end (2.394).
ZONE_Z = NormalDist().inv_cdf(1.0 - (1.0 - ZONE_CONFIDENCE) / 2)


def percentiles(r) -> dict:
    """{p10, p50, p90} (m) of runouts ``r``."""
    return {f"p{q}": float(np.percentile(r, q)) for q in QUANTILES}


def field_summary(data) -> dict:
    """The field's side: percentiles with intervals, spread, KS critical value, fall line,
    lateral scatter, zone levels and counts with intervals (``data``: AuthumeData)."""
    r = data.field_runout
    n = len(r)
    p = percentiles(r)
    intervals = {f"p{q}": dist.quantile_interval(r, q / 100) for q in QUANTILES}
    direction = dist.fall_line(data.release_point, data.stops)
    levels = zones.zone_levels(data.terrain, data.release_point, direction)
    counts = zones.zone_counts(zones.classify_zones(data.terrain, data.stops[:, 0],
                                                    data.stops[:, 1], levels))
    zone_rows = {k: dict(count=counts[k], share=counts[k] / n,
                         interval=list(dist.wilson_interval(counts[k], n, z=ZONE_Z)))
                 for k in zones.ZONES}
    return dict(
        n=n, **p, min=float(r.min()), max=float(r.max()), intervals=intervals,
        spread=p["p90"] - p["p10"], ks_critical=dist.ks_critical_value(n),
        ks_critical_asymptotic=1.3581 / np.sqrt(n),
        fall_line=[float(v) for v in direction],
        lateral_sd=dist.across_scatter(data.stops, data.release_point, direction),
        zone_levels=[float(v) for v in levels], zones=zone_rows,
        zone_confidence=ZONE_CONFIDENCE, outside=counts["outside"])


def run_metrics(data, field: dict, runout, x, y, ensembles) -> dict:
    """The metrics of one simulated configuration: ``runout``, ``x``, ``y`` (m) of all its
    stops, ``ensembles`` the runouts of each block over the events (block order of
    ``data``)."""
    obs = data.field_runout
    p = percentiles(runout)
    pit = dist.pit_values(ensembles, obs, seed=0)
    outer = dist.outer_share(pit)
    k_outer = int(round(outer * len(pit)))
    lo, hi = dist.wilson_interval(k_outer, len(pit))
    shape = "U (too narrow)" if lo > 0.2 else "hump (too wide)" if hi < 0.2 else "flat"
    counts = zones.zone_counts(zones.classify_zones(data.terrain, x, y, field["zone_levels"]))
    m = len(runout)
    lateral = dist.across_scatter(np.stack([x, y], axis=1), data.release_point,
                                  field["fall_line"])
    return dict(
        percentiles=p, spread=p["p90"] - p["p10"],
        spread_ratio=(p["p90"] - p["p10"]) / field["spread"],
        p50_error=p["p50"] / field["p50"] - 1.0,
        ks=dist.ks_distance(runout, obs), ks_critical=field["ks_critical"],
        crps_m=float(np.mean([dist.crps_ensemble(e, yy) for e, yy in zip(ensembles, obs,
                                                                        strict=True)])),
        pit=dict(n=len(pit), histogram=dist.pit_histogram(pit).tolist(), outer_share=outer,
                 outer_interval=[lo, hi], below_p10=float(np.mean(pit < 0.1)),
                 above_p90=float(np.mean(pit > 0.9)), shape=shape),
        lateral_sd=lateral, lateral_ratio=lateral / field["lateral_sd"],
        zones={k: dict(count=counts[k], share=counts[k] / m,
                       inside=bool(field["zones"][k]["interval"][0] <= counts[k] / m
                                   <= field["zones"][k]["interval"][1]))
               for k in zones.ZONES},
        outside=counts["outside"], epsilon_noise=epsilon_noise(runout, len(obs)),
        size_dependence=_size_dependence(ensembles, data.mass_kg, obs))


def _size_dependence(ensembles, mass_kg, obs) -> dict | None:
    """:func:`simulator.calibration.distribution.size_dependence` of runout on mass, with
    event k = the k-th stop of every block (None when the blocks' ensembles differ in
    size)."""
    sizes = {len(e) for e in ensembles}
    if len(sizes) != 1 or sizes.pop() < 2:
        return None
    return dist.size_dependence(np.stack(ensembles, axis=1), mass_kg, obs)


def epsilon_noise(runout, n: int, draws: int = 200, seed: int = 0) -> dict:
    """{median, p90} of Eq. 4.21 between the curve of ``runout`` (m) and the ECDFs of
    ``draws`` samples of ``n`` values drawn from it (with replacement, seeded)."""
    r = np.asarray(runout, dtype=np.float64)
    curve = cal.ecdf_curve(r)
    rng = np.random.default_rng(seed)
    e = np.array([cal.epsilon(curve, cal.ecdf_curve(rng.choice(r, n))) for _ in range(draws)])
    return dict(median=float(np.median(e)), p90=float(np.percentile(e, 90)))


def verdicts(metrics: dict) -> dict:
    """The uncalibrated targets, judged: {p50, spread, ks, lateral: bool}."""
    lo, hi = TARGETS["spread"]
    llo, lhi = TARGETS["lateral"]
    return dict(p50=abs(metrics["p50_error"]) <= TARGETS["p50"],
                spread=lo <= metrics["spread_ratio"] <= hi,
                ks=metrics["ks"] < metrics["ks_critical"],
                lateral=llo <= metrics["lateral_ratio"] <= lhi)


def calibrated_verdicts(metrics: dict) -> dict:
    """The calibrated targets, judged: {p50, spread, ks, zones: bool}."""
    lo, hi = CALIBRATED_TARGETS["spread"]
    return dict(p50=abs(metrics["p50_error"]) <= CALIBRATED_TARGETS["p50"],
                spread=lo <= metrics["spread_ratio"] <= hi,
                ks=metrics["ks"] <= CALIBRATED_TARGETS["ks"],
                zones=all(z["inside"] for z in metrics["zones"].values()))


def smoothing_bandwidth(runout) -> float:
    """Silverman's rule of thumb (m) on runouts ``runout`` (m): 0.9 min(sd, IQR / 1.34)
    n^(-1/5), the kernel of :func:`perfect_model`'s smoothed bootstrap."""
    r = np.asarray(runout, dtype=np.float64)
    q75, q25 = np.percentile(r, [75, 25])
    return float(0.9 * min(np.std(r, ddof=1), (q75 - q25) / 1.34) * r.size ** -0.2)


def _zone_metrics(field_labels, sim_labels) -> dict:
    """{zone: {inside}} of simulated zone labels against the field labels' intervals."""
    n, m = len(field_labels), len(sim_labels)
    out = {}
    for k in zones.ZONES:
        lo, hi = dist.wilson_interval(int(np.sum(field_labels == k)), n, z=ZONE_Z)
        out[k] = dict(inside=bool(lo <= np.sum(sim_labels == k) / m <= hi))
    return out


def _perfect_replicate(rng, stops, labels, origin, n, m, h, ks_critical) -> dict:
    """The metrics of one replicate: m simulated and n field stops both drawn from the
    smoothed field distribution (a stop picked at random, displaced by N(0, h^2) per axis,
    its zone kept)."""
    def draw(k):
        i = rng.integers(0, len(stops), k)
        return stops[i] + h * rng.standard_normal((k, 2)), labels[i]

    sim, sim_z = draw(m)
    fld, fld_z = draw(n)
    line = dist.fall_line(origin, fld)
    return dict(_sample_metrics(sim, fld, origin, line, ks_critical),
                zones=_zone_metrics(fld_z, sim_z))


def _sample_metrics(sim, fld, origin, line, ks_critical: float) -> dict:
    """The metrics :func:`verdicts` judges, of simulated stops ``sim`` against field stops
    ``fld`` (m, (k, 2)), runouts from ``origin``, the lateral scatter across ``line``."""
    rs, rf = (np.hypot(*(p - origin).T) for p in (sim, fld))
    ps, pf = percentiles(rs), percentiles(rf)
    return dict(
        p50_error=ps["p50"] / pf["p50"] - 1.0,
        spread_ratio=(ps["p90"] - ps["p10"]) / (pf["p90"] - pf["p10"]),
        ks=dist.ks_distance(rs, rf), ks_critical=ks_critical,
        lateral_ratio=dist.across_scatter(sim, origin, line)
        / dist.across_scatter(fld, origin, line))


def perfect_model(stops, origin, zone_labels, m: int, n: int | None = None,
                  replicates: int = 400, seed: int = 0, bandwidth: float | None = None) -> dict:
    """The pass rate of each target for a PERFECT model at this sample size.

    The model's distribution is the field's own, smoothed: a field stop (``stops`` (N, 2),
    m) picked at random and displaced by an isotropic normal kernel of ``bandwidth`` m per
    axis (default :func:`smoothing_bandwidth` of the field runouts from ``origin``), carrying
    its zone (``zone_labels``, N). Each of ``replicates`` replicates (seeded ``seed``) draws
    ``m`` simulated and ``n`` (default N) field stops from it and judges them with
    :func:`verdicts` and :func:`calibrated_verdicts` exactly as a run is judged (the fall
    line and the zone intervals from the drawn field stops). The simulated stops are
    independent draws: the simulation's own per-block correlation is not modelled.

    Returns {uncalibrated: {p50, spread, ks, lateral, all}, calibrated: {p50, spread, ks,
    zones, all}: pass rates in [0, 1] (each a mean of ``replicates`` Bernoulli outcomes:
    standard error <= 0.5 / sqrt(replicates)), n, m, replicates, seed, bandwidth_m}.
    """
    stops = np.asarray(stops, dtype=np.float64).reshape(-1, 2)
    labels = np.asarray(zone_labels)
    origin = np.asarray(origin, dtype=np.float64)
    n = len(stops) if n is None else int(n)
    if len(labels) != len(stops) or n < 2 or m < 2 or replicates < 1:
        raise ParameterError(f"perfect_model needs one zone per stop, n >= 2, m >= 2 and "
                             f"replicates >= 1; got {len(labels)} zones for {len(stops)} "
                             f"stops, n = {n}, m = {m}, replicates = {replicates}")
    h = smoothing_bandwidth(np.hypot(*(stops - origin).T)) if bandwidth is None else bandwidth
    rng = np.random.default_rng(seed)
    ks_critical = dist.ks_critical_value(n)
    unc, calib = [], []
    for _ in range(replicates):
        r = _perfect_replicate(rng, stops, labels, origin, n, m, h, ks_critical)
        unc.append(verdicts(r))
        calib.append(calibrated_verdicts(r))

    def rates(rows):
        out = {k: float(np.mean([row[k] for row in rows])) for k in rows[0]}
        out["all"] = float(np.mean([all(row.values()) for row in rows]))
        return out

    return dict(uncalibrated=rates(unc), calibrated=rates(calib), n=n, m=int(m),
                replicates=replicates, seed=seed, bandwidth_m=float(h))


def shrunk_bootstrap(points, m: int, bandwidth: float, rng) -> np.ndarray:
    """``m`` draws (m, (m, k)) from ``points`` (n, k), m: resampled with replacement, and
    with ``bandwidth`` h > 0 (m) each displaced by N(0, h^2) per axis and shrunk towards
    the points' mean by 1 / sqrt(1 + h^2 / s^2), s their standard deviation on that axis
    (ddof 0): the shrunk smoothed bootstrap (Silverman 1986, 6.4.3), whose distribution has
    the points' mean and variance on every axis. ``rng``: a numpy Generator."""
    p = np.asarray(points, dtype=np.float64)
    draw = p[rng.integers(0, len(p), m)]
    if bandwidth > 0.0:
        mean, sd = p.mean(axis=0), p.std(axis=0)
        shrink = 1.0 / np.sqrt(1.0 + (bandwidth / np.where(sd > 0, sd, np.inf)) ** 2)
        draw = mean + (draw + bandwidth * rng.standard_normal(draw.shape) - mean) * shrink
    return draw


def exact_fit_rate(stops, origin, fitted, held, m: int | None = None, replicates: int = 400,
                   seed: int = 0, bandwidth: float = 0.0) -> dict:
    """How often a calibration that reproduced its fitted half EXACTLY would pass the
    held-out half's (uncalibrated) targets: how far apart the two halves of a split are.

    Not a ceiling and not a perfect model's rate (that is :func:`perfect_model` at the
    held-out size): a real calibration does not reproduce its half, it lands between the
    halves and the population. Conditional on the split, this reads the two halves against
    each other, like a two-sample statistic: a low rate says the halves differ by more than
    the targets allow (P1's mass-alternating halves put 8 and 12 of the 20 bench stops
    apart; their medians are 48.4 and 39.6 m, 22 % apart, against the median's +-15 %).

    The model is the fitted half's stops ``stops[fitted]`` (m, (N, 2)) in the frame of the
    held-out fall line (along, across), drawn by :func:`shrunk_bootstrap`: ``bandwidth`` 0,
    the default, is the plain bootstrap (the half's distribution itself); h > 0 (m) smooths
    it and keeps each axis's mean and variance. A bandwidth of Silverman's rule on P1's
    bimodal runouts (4-6 m, against a bench cluster of sd 1.6 m) fills the gap between the
    bench and the floor and moves the median by 2-3 m: keep it 0 for such data. Each of
    ``replicates`` replicates draws ``m`` (default 40 per held-out block, the report's
    events) simulated stops and judges them
    against the held-out half's ACTUAL stops ``stops[held]`` with :func:`verdicts` (fall
    line and KS critical value from the held-out stops).

    Returns {p50, spread, ks, lateral, all: pass rates in [0, 1] (standard error
    <= 0.5 / sqrt(replicates)), fitted, held (block counts), m, replicates, seed,
    bandwidth_m}.
    """
    stops = np.asarray(stops, dtype=np.float64).reshape(-1, 2)
    fitted = np.asarray(fitted, dtype=np.int64).ravel()
    held = np.asarray(held, dtype=np.int64).ravel()
    origin = np.asarray(origin, dtype=np.float64)
    m = 40 * held.size if m is None else int(m)
    idx = np.concatenate([fitted, held])
    if (fitted.size < 2 or held.size < 2 or replicates < 1 or m < 2 or not bandwidth >= 0.0
            or idx.min() < 0 or idx.max() >= len(stops) or np.unique(idx).size != idx.size):
        raise ParameterError(
            f"exact_fit_rate needs >= 2 fitted and >= 2 held-out stops, disjoint and within "
            f"0..{len(stops) - 1}, m >= 2, replicates >= 1 and a bandwidth >= 0; got "
            f"{fitted.size} and {held.size} stops, m = {m}, replicates = {replicates}, "
            f"bandwidth = {bandwidth}")
    fld = stops[held]
    rf = np.hypot(*(fld - origin).T)
    pf = percentiles(rf)
    line = dist.fall_line(origin, fld)
    across = dist.across_scatter(fld, origin, line)
    if not (pf["p90"] > pf["p10"] and across > 0.0 and pf["p50"] > 0.0):
        raise ParameterError("the held-out stops need a spread (p90 > p10), a lateral scatter "
                             "and a median runout above 0")
    frame = np.array([line, [-line[1], line[0]]])             # rows: along, across
    model = (stops[fitted] - origin) @ frame.T
    crit = dist.ks_critical_value(held.size)
    rng = np.random.default_rng(seed)
    rows = []
    for _ in range(replicates):
        sim = origin + shrunk_bootstrap(model, m, bandwidth, rng) @ frame
        rows.append(verdicts(_sample_metrics(sim, fld, origin, line, crit)))
    out = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
    out["all"] = float(np.mean([all(r.values()) for r in rows]))
    return dict(out, fitted=int(fitted.size), held=int(held.size), m=m,
                replicates=replicates, seed=seed, bandwidth_m=float(bandwidth))


def field_zone_labels(data, field: dict) -> np.ndarray:
    """The zone of each field stop (:func:`simulator.authume_zones.classify_zones`)."""
    return np.asarray(zones.classify_zones(data.terrain, data.stops[:, 0], data.stops[:, 1],
                                           field["zone_levels"]))


def block_ensembles(deposits, origin, n_blocks: int) -> list[np.ndarray]:
    """Runouts (m, from ``origin``) of each block over the events."""
    d = deposits.copy()
    d["runout"] = np.hypot(d["x"] - origin[0], d["y"] - origin[1])
    return cal.block_ensembles(d, n_blocks)
