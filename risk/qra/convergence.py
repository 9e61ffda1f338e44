"""The stop rule's verdict: stop simulating a scenario once its risk is known well enough.

Pure functions, no Django (ADR 0011; the rule's parameters and rounds: ``risk.core.rounds``).
A scenario runs in rounds of releases (the first ``min_releases``, then doubling up to
``n_releases``). After each round, for every trail section, its contribution to the section's
risk, ``R = N_i sum_f P_f(X/D) P_f(T/X) V_f`` (Eq. 4.22 for this class and configuration,
with the site's exposure law ``exposure_cap``), is estimated per batch of releases and its
``level`` interval computed over the batches as the QRA computes it
(``risk.qra.uncertainty.segment_bootstrap``: the percentile interval widened for few batches,
united with the bootstrap-t one, its upper end at least ``safe_upper`` of the most one release
adds at ``W_ref``, below). The scenario has *converged* when, for every section,

- at least ``min_hits`` releases reached it, the interval's half-width is at most
  ``max(relative * R, absolute)`` (per year) **on this round and on the previous one**, and,
  where the relative target is the one that binds (half-width above ``absolute``), no single
  batch carries more than ``relative / 2`` of the summed batch risks (the *tail guard*,
  ``TAIL_SHARE``); or
- fewer than ``min_hits`` releases reached it (none included) and the exact bound on its risk,
  ``N_i p_level(hits, n) P(death | W_ref, max_f V_f)`` (``p_level`` the one-sided exact
  Clopper-Pearson upper bound of a probability seen ``hits`` times in n trials, about 3/n for
  none; ``P(death | W, V)`` the site's law, ``risk.qra.exposure.fatal_event_probability``, at
  ``W_ref``, the widest affected width seen in the scenario, at least the block's diameter,
  and the class's largest V over every f), is at most ``absolute`` (ADR 0013).

Why two rounds and the tail guard (ADR 0011): the rare wide fronts that carry much of a
section's risk may not have been drawn yet; a round that has not seen them looks precise and
stopping on it alone biases the stopped estimates low (on a model where 0.3 % of the hits are
a 100 m front: -6.5 % on average, the stopped interval covering the truth 63 % of the time).
The previous round's verdict is not stored: it is recomputed from the batches of the previous
round (a prefix of this one's, the rounds being fixed sets of releases), so it is exactly the
verdict that round had, whatever happened between.

With ``rule.settle == "decision"`` (ADR 0017) and N_i known, a section is settled instead
when the interval of its *individual* risk (one person walking ``trips_per_year`` times,
what the acceptability lines ``lower_line`` and ``upper_line`` read against;
``risk.qra.exposure.presence_probability``) lies clear of the lines. The rule judges one
scenario (one class of one configuration) while the lines judge the section's total over
the configuration's ``classes`` scenarios; the reading is on the safe side: this class's
upper end against ``line / classes`` (its share of the budget: every class below it puts the
total below the line) and its lower end against ``line`` itself (one class above a line puts
the total above it, whatever the others). So a section is settled, ``settled_by``:

- ``"negligible"``: upper end below ``lower_line / (10 classes)``;
- ``"below"``: upper end below ``lower_line / classes``;
- ``"between"``: lower end above ``lower_line`` and upper end below ``upper_line / classes``;
- ``"above"``: lower end above ``upper_line``;

and every class of a configuration settled puts the section's total on one side of each
line (a class ``"above"``: the total is above; else one ``"between"``: the total is
between, every upper end being below ``upper_line / classes``; else all below). The
section-level guarantee (the total on the claimed side of each line with probability at
least ``level``, given each interval's coverage): a claim read off the high ends is wrong
only if one class whose true risk exceeds its share has its high end below the share (one
class's one-sided miss, no correction needed); a claim read off a low end can be wrong by
any of the K classes, so the low end is read at the Bonferroni level ``1 - (1 - level) /
K`` (:func:`lower_end_level`). With fewer than ``min_hits`` hits the low end is 0 and the
high end the exact bound at ``level``. An interval
that straddles a line never settles. Fewer than ``min_hits`` hits: only the exact bound
(``N_i p_level max V P(present | W_ref)``) settles, and only below; with ``min_hits`` or
more, the interval, in the same zone on two rounds in a row and while no batch carries
more than ``TAIL_SHARE`` of the risk. Under a
stratified allocation the hits are counted one by one and the bound is
``risk.qra.uncertainty.stratified_upper`` (safe under any allocation).

Every decision reads whole rounds (a fixed set of releases, the same whatever the workers):
the same inputs stop at the same release, bit for bit. When N_i is unknown (no active
magnitude-frequency row) only the relative criterion applies.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from risk.analyses.reach import int_keys
from risk.core.rounds import StopRule, round_ends
from risk.qra.engine import Vulnerability, vulnerability_of
from risk.qra.exposure import (
    DEFAULT_EXPOSURE_CAP,
    DEFAULT_TRIPS_PER_YEAR,
    SectionLike,
    check_exposure_cap,
    fatal_event_probability,
    presence_probability,
)
from risk.qra.uncertainty import exact_upper, segment_bootstrap, stratified_upper

__all__ = [
    "CONDITIONAL_NOTE",
    "TAIL_SHARE",
    "SectionVerdict",
    "StopVerdict",
    "decision_zone",
    "largest_vulnerability",
    "lower_end_level",
    "settled_summary",
    "stop_verdict",
]

#: The tail guard: the relative criterion does not settle a section while one batch carries
#: more than ``TAIL_SHARE * relative`` of the summed batch risks (ADR 0011); the decision
#: rule's interval is not trusted while one batch carries more than ``TAIL_SHARE`` of it
#: (ADR 0017: it asks which side of a line, not +-10 %).
TAIL_SHARE = 0.5


@dataclass(frozen=True)
class SectionVerdict:
    """One section's state after a round: risk (per year), its interval, the criterion met.

    ``tail_share``: the largest batch's share of the summed batch risks (None when the
    interval was not judged)."""

    section: str
    risk: float
    low: float | None
    high: float | None
    converged: bool
    why: str
    tail_share: float | None = None
    #: The criterion that settled it ("relative", "absolute", "bound"; under the decision
    #: rule "negligible", "below", "between", "above"), "" while open.
    settled_by: str = ""
    #: The individual risk (per year) and its interval (estimate, low, high): what the
    #: decision rule judges; reported under the relative rule too when N_i is known.
    individual: tuple[float, float, float] | None = None
    #: True when the scenario stopped because the decision rule settled every section:
    #: ``risk`` and ``individual`` are then estimates *conditional on stopping here*,
    #: pulled away from the lines (the rule stops when an estimate sits clear of a line;
    #: ADR 0017), not unbiased; the zone (``settled_by``) is what the rule guarantees.
    conditional: bool = False

    @property
    def relative_half_width(self) -> float | None:
        if self.low is None or self.high is None or self.risk <= 0:
            return None
        return 0.5 * (self.high - self.low) / self.risk


@dataclass(frozen=True)
class StopVerdict:
    """The scenario's state after a round: stop or not, and why."""

    stop: bool
    reason: str
    releases: int
    sections: list[SectionVerdict] = field(default_factory=list)
    #: Risk (per year) at or below which a section's uncertainty does not matter: the rule's
    #: ``absolute`` when N_i is known, else 0.
    floor: float = 0.0

    @property
    def max_relative_half_width(self) -> float | None:
        """The widest CI relative to its risk among the sections whose half-width is above
        ``floor``: the ones the relative criterion judges (a section within the absolute
        floor has converged however wide its interval is relative to a tiny risk); None when
        there is none."""
        widths = [
            s.relative_half_width
            for s in self.sections
            if s.relative_half_width is not None and 0.5 * (s.high - s.low) > self.floor
        ]
        return max(widths) if widths else None


@dataclass(frozen=True)
class _Law:
    """What turns a section's batches into a risk and a bound: the rule, N_i (1 when
    unknown), V, its largest value over every f, and the site's exposure law."""

    rule: StopRule
    frequency: float
    known: bool
    vulnerability: Vulnerability
    largest_v: float
    cap: str
    trips: float = DEFAULT_TRIPS_PER_YEAR
    classes: int = 1

    @property
    def decision(self) -> bool:
        """The decision rule judges (chosen, and N_i known: the lines need a risk per year)."""
        return self.rule.settle == "decision" and self.known


def largest_vulnerability(vulnerability: Vulnerability) -> float:
    """The largest V_f over every f of a constant or a step mapping (every step's value; f
    has no upper end); 1 for a callable, whose largest value is not known here (V <= 1: the
    safe side). Pass the exact value to :func:`stop_verdict` when the caller knows it."""
    if isinstance(vulnerability, Mapping):
        steps = int_keys(vulnerability)
        return max((vulnerability_of(steps, f) for f in steps), default=1.0)
    if callable(vulnerability):
        return 1.0
    return vulnerability_of(vulnerability, 1)


@dataclass(frozen=True)
class _Series:
    """One section's batches in release order, as arrays: releases per batch (``n``),
    releases counted, releases reaching (f >= 1), the widest mean affected width of its f
    (m, 0 if none reached) and its risk (per year)."""

    name: str
    section: SectionLike
    releases: np.ndarray
    counted: np.ndarray
    hits: np.ndarray
    widest: np.ndarray
    risks: np.ndarray
    individual: np.ndarray
    #: Per batch ``min_s n_s / pi_s`` under a stratified allocation (ADR 0017), else None.
    effective: np.ndarray | None = None

    def prefix(self, releases: int) -> _Series:
        """The batches of the first ``releases`` releases (a round's: a prefix)."""
        keep = int(np.searchsorted(np.cumsum(self.releases), releases, side="right"))
        arrays = (self.releases, self.counted, self.hits, self.widest, self.risks)
        effective = None if self.effective is None else self.effective[:keep]
        return _Series(
            self.name,
            self.section,
            *(a[:keep] for a in arrays),
            self.individual[:keep],
            effective,
        )

    def bound_probability(self, level: float) -> float:
        """The exact one-sided ``level`` bound on P(X:D): Clopper-Pearson on the releases, or
        the stratified bound on the effective sample (ADR 0017)."""
        hits = int(np.sum(self.hits))
        if self.effective is not None:
            return stratified_upper(hits, float(np.sum(self.effective)), level)
        return exact_upper(hits, max(int(np.sum(self.counted)), 1), level)


def _series(name: str, section: SectionLike, batches: Sequence[Mapping], law: _Law) -> _Series:
    """A section's batches read once. Each batch's risk (per year) is ``N_i sum_{f >= 1}
    (c_f / n) P(death | W_f, V_f)``, ``c_f`` its releases with f fragments reaching, ``n`` the
    releases it counted and ``W_f`` their mean affected width: ``risk.qra.engine.class_risk``
    of the batch alone, every term through the site's law (``fatal_event_probability``)."""
    m = len(batches)
    counted, hits, widest = np.zeros(m), np.zeros(m), np.zeros(m)
    rows, widths, fragments, shares = [], [], [], []
    stratified = m > 0 and "effective" in batches[0]
    for b, batch in enumerate(batches):
        counts, width_sums = int_keys(batch["counts"]), int_keys(batch["width_sum"])
        counted[b] = total = float(sum(counts.values()))
        for f, count in counts.items():
            if f < 1 or count <= 0:
                continue
            if f not in width_sums:
                raise ValueError(f"section {name!r}: a batch has no affected width for f = {f}")
            hits[b] += 0 if stratified else count
            rows.append(b)
            fragments.append(f)
            shares.append(count / total)
            widths.append(float(width_sums[f]) / count)
            widest[b] = max(widest[b], widths[-1])
    risks, individual = np.zeros(m), np.zeros(m)
    if rows:
        v = {f: vulnerability_of(law.vulnerability, f) for f in sorted(set(fragments))}
        v_rows = np.array([v[f] for f in fragments])
        fatal = fatal_event_probability(
            section.visitors_per_day,
            np.array(widths),
            section.person_width_m,
            section.walking_speed_kmh,
            v_rows,
            law.cap,
        )
        weighted = law.frequency * np.array(shares)
        np.add.at(risks, np.array(rows), weighted * fatal)
        presence = _presence(law, section, np.array(widths))
        np.add.at(individual, np.array(rows), weighted * v_rows * presence)
    releases = np.array([float(batch["n"]) for batch in batches])
    effective = None
    if stratified:
        hits = np.array([float(batch.get("hits", 0)) for batch in batches])
        effective = np.array([float(batch["effective"]) for batch in batches])
    return _Series(name, section, releases, counted, hits, widest, risks, individual, effective)


def _presence(law: _Law, section, widths):
    """P(one person walking ``trips`` times is in the strip) at each width (m): the
    exposure law's ``presence_probability``, linear in W below its cap of 1."""
    args = (section.person_width_m, section.walking_speed_kmh)
    at_zero = presence_probability(law.trips, 0.0, *args)
    slope = presence_probability(law.trips, 1.0, *args) - at_zero
    return np.minimum(1.0, at_zero + slope * np.asarray(widths, dtype=np.float64))


def stop_verdict(
    *,
    rule: StopRule,
    releases: int,
    n_releases: int,
    sections: Sequence[tuple[str, SectionLike, Sequence[Mapping]]],
    annual_frequency: float | None,
    vulnerability: Vulnerability,
    block_diameter_m: float,
    exposure_cap: str = DEFAULT_EXPOSURE_CAP,
    largest_v: float | None = None,
    trips_per_year: float = DEFAULT_TRIPS_PER_YEAR,
    classes: int = 1,
) -> StopVerdict:
    """Whether a scenario stops after a round of ``releases`` (all its batches so far).

    Parameters
    ----------
    rule : StopRule
    releases, n_releases : int
        Releases done (whole rounds) and the most the scenario may run.
    sections : sequence of (name, section, batches)
        For each trail section its exposure parameters (``visitors_per_day`` persons/day,
        ``person_width_m`` m, ``walking_speed_kmh`` km/h) and its batches in release order:
        ``{"n": releases, "counts": {f: releases}, "width_sum": {f: m}}``.
    annual_frequency : float or None
        N_i of the class, events/yr; None when unknown.
    vulnerability : float, mapping or callable
        V_if of the class (as ``risk.qra.engine.ClassInput``).
    block_diameter_m : float
        Diameter of the class's largest released block (m), the smallest reference width.
    exposure_cap : {"poisson", "thesis"}
        The site's law of P(at least one death | event) (``fatal_event_probability``).
    largest_v : float, optional
        The class's largest V_f over every f (default: :func:`largest_vulnerability`).
    trips_per_year : float
        Trips/yr of the person whose individual risk the decision rule judges.
    classes : int
        Scenarios (volume classes) summed in the section's total of this configuration,
        >= 1: the decision rule's share of each line (module docstring).

    Returns
    -------
    StopVerdict
        ``stop`` when every section converged or all releases are done.
    """
    early = _early_verdict(rule, releases, n_releases, sections)
    if early is not None:
        return early
    if isinstance(classes, bool) or int(classes) != classes or classes < 1:
        raise ValueError(f"classes must be an integer >= 1, got {classes!r}")
    law = _Law(
        rule,
        float(annual_frequency) if annual_frequency is not None else 1.0,
        annual_frequency is not None,
        vulnerability,
        float(largest_v) if largest_v is not None else largest_vulnerability(vulnerability),
        check_exposure_cap(exposure_cap),
        float(trips_per_year),
        int(classes),
    )
    series = [_series(name, section, batches, law) for name, section, batches in sections]
    judged = _judge_round(law, series, block_diameter_m)
    previous = _previous_round_end(releases, n_releases, rule)
    if any(by == "interval" for _, by in judged):
        before = (
            _judge_round(law, [s.prefix(previous) for s in series], block_diameter_m)
            if previous
            else None
        )
        judged = [_confirm(now, before, i, previous, law.decision) for i, now in enumerate(judged)]
    floor = rule.absolute if law.known and not law.decision else 0.0
    return _round_verdict(law, releases, n_releases, [v for v, _ in judged], floor)


def _early_verdict(rule, releases, n_releases, sections) -> StopVerdict | None:
    """The verdict that needs no section's numbers (off, first round, no section), or None."""
    last = releases >= n_releases
    if last and not (rule.enabled and sections and releases > 0):
        return StopVerdict(True, f"all {n_releases} releases", releases, [])
    if not rule.enabled:
        return StopVerdict(False, "the stop rule is off", releases, [])
    if releases < min(rule.min_releases, n_releases):
        return StopVerdict(False, f"{releases} of the first {rule.min_releases} releases", releases)
    if not sections:
        return StopVerdict(False, "no trail section to judge by: every release runs", releases)
    return None


def _previous_round_end(releases: int, n_releases: int, rule: StopRule) -> int:
    """The releases the round before this one ended at; 0 on the first round."""
    return max((end for end in round_ends(n_releases, rule) if end < releases), default=0)


def _confirm(now, before, index: int, previous: int, decision: bool = False):
    """A section settled by its interval on this round stays settled only if it converged
    on the previous round too: by either criterion under the relative rule, in the *same
    zone* under the decision rule (``decision``: a section "below" on one round and
    "between" on the next has not settled on either side of the lower line)."""
    verdict, by = now
    if by != "interval":
        return now
    then = before[index][0] if before is not None else None
    if (
        then is not None
        and then.converged
        and (not decision or then.settled_by == verdict.settled_by)
    ):
        return dataclasses.replace(verdict, why=verdict.why + f"; held at {previous} too"), by
    when = f"not at {previous} releases" if before is not None else "first round"
    if then is not None and then.converged:
        when = f"{then.settled_by} at {previous} releases, not {verdict.settled_by}"
    why = f"{verdict.why}; needs two rounds in a row ({when})"
    return dataclasses.replace(verdict, converged=False, why=why, settled_by=""), "open"


def _judge_round(law: _Law, series: list[_Series], block_diameter_m: float):
    """Every section's (verdict, criterion) on the given batches: criterion ``"bound"``
    (settled by its exact bound), ``"interval"`` (by its interval, pending the previous
    round) or ``"open"``. W_ref (m): the widest mean affected width of any batch at any
    section, at least the block's diameter; the width a bound on a rarely or never reached
    section assumes."""
    reference_width_m = max(
        [float(block_diameter_m)] + [float(np.max(s.widest)) for s in series if s.widest.size]
    )
    return [_section_verdict(s, law, reference_width_m) for s in series]


def _harm(series: _Series, law: _Law, width_m: float, individual: bool = False) -> float:
    """P(death | W, max_f V_f) through the site's exposure law (which increases with W and V,
    so the largest of both bounds every release's); ``individual``: max_f V_f P(present | W)."""
    section = series.section
    if individual:
        return law.largest_v * float(_presence(law, section, width_m))
    return float(
        fatal_event_probability(
            section.visitors_per_day,
            width_m,
            section.person_width_m,
            section.walking_speed_kmh,
            law.largest_v,
            law.cap,
        )
    )


def _exact_bound(series: _Series, law: _Law, width_m: float, individual: bool = False) -> float:
    """N_i p_level(hits, n) P(death | W_ref, max_f V_f): the exact (Clopper-Pearson) one-sided
    bound on the section's risk (per year), ADR 0013, through the site's exposure law
    (:func:`_harm`); ``individual``: N_i p_level max_f V_f P(present | W_ref), the individual
    risk's. Under a stratified allocation p_level is the stratified bound (ADR 0017)."""
    harm = _harm(series, law, width_m, individual)
    return law.frequency * series.bound_probability(law.rule.level) * harm


def _largest_release(series: _Series, law: _Law, width_m: float, individual: bool = False) -> float:
    """The most one release adds to the section's estimate (per year): ``N_i P(death | W_ref,
    max_f V_f) / n`` (n the releases counted, or the summed effective sample under a
    stratified allocation: the most one weighted release counts); ``individual``: the
    individual risk's. The weight of the interval's safe-side upper end
    (``risk.qra.uncertainty.safe_upper``, ADR 0013), as the QRA's (``class_bounds``)."""
    if series.effective is not None:
        releases = float(np.sum(series.effective))
    else:
        releases = float(np.sum(series.counted))
    if releases <= 0.0:
        return 0.0
    return law.frequency * _harm(series, law, width_m, individual) / releases


def _section_verdict(series: _Series, law: _Law, reference_width_m: float):
    """One section after a round, with the criterion that settled it. Fewer than
    ``min_hits`` releases reaching it: not settled by the relative criterion (a sample that
    has not yet seen a wide-front release looks precise and would stop low), only by its exact
    bound below ``absolute``. Otherwise the interval's half-width against ``max(relative R,
    absolute)``, with the tail guard where the relative target binds."""
    if law.decision:
        return _decision_verdict(series, law, reference_width_m)
    verdict, by = _relative_verdict(series, law, reference_width_m)
    if law.known:  # reported alongside (the decision rule's quantity), not judged
        individual = _individual_interval(series, law, reference_width_m)
        verdict = dataclasses.replace(verdict, individual=individual)
    return verdict, by


def _relative_verdict(series: _Series, law: _Law, reference_width_m: float):
    """The relative rule's verdict of one section (:func:`_section_verdict`)."""
    rule, name = law.rule, series.name
    n, hits = int(np.sum(series.counted)), int(np.sum(series.hits))
    largest = _largest_release(series, law, reference_width_m)
    if hits < rule.min_hits:
        bound = _exact_bound(series, law, reference_width_m)
        ok = law.known and bound <= rule.absolute
        by = "bound" if ok else "open"
        if hits == 0:
            why = f"never reached in {n} releases; risk < {bound:.2g}/yr"
            return SectionVerdict(name, 0.0, 0.0, bound, ok, why, settled_by=by * ok), by
        # the exact bound is the upper end: the bootstrap of a handful of hits is not trusted
        # (its bootstrap-t end reached 5.3e3 /yr for 3 hits in 100 batches on avaGar)
        estimate = _pooled(series, series.risks)
        why = (
            f"{hits} hits in {n} releases (fewer than min_hits = {rule.min_hits}); "
            f"risk < {bound:.2g}/yr"
        )
        return SectionVerdict(name, estimate, 0.0, bound, ok, why, settled_by=by * ok), by
    estimate, low, high = _interval(series, rule, largest_release=largest)
    if low is None:
        return SectionVerdict(name, estimate, None, None, False, "one batch"), "open"
    return _interval_verdict(name, estimate, low, high, _tail_share(series), law)


def _interval_verdict(name, estimate, low, high, share, law: _Law):
    """The interval criterion: within the absolute floor, or within the relative target
    with no batch carrying more than ``TAIL_SHARE * relative`` of the risk."""
    rule = law.rule
    half = 0.5 * (high - low)
    floor = rule.absolute if law.known else 0.0
    target = max(rule.relative * estimate, floor)
    tail_limit = TAIL_SHARE * rule.relative
    ok = half <= floor or (half <= rule.relative * estimate and share <= tail_limit)
    why = f"CI half-width {half:.2g}/yr vs target {target:.2g}/yr"
    if half > floor and share > tail_limit:
        why += f"; one batch carries {share:.0%} of the risk (> {tail_limit:.0%}: the tail guard)"
    settled_by = ("absolute" if half <= floor else "relative") if ok else ""
    verdict = SectionVerdict(name, estimate, low, high, ok, why, share, settled_by)
    return verdict, "interval" if ok else "open"


def decision_zone(low: float, high: float, rule: StopRule, classes: int = 1) -> str:
    """Where one class's individual-risk interval [low, high] (per year) puts the section's
    total of ``classes`` classes against the lines (module docstring): ``"negligible"``,
    ``"below"``, ``"between"``, ``"above"``, or ``""`` (it straddles a line: open)."""
    lower, upper = rule.lower_line, rule.upper_line
    if high < lower / (10.0 * classes):
        return "negligible"
    if high < lower / classes:
        return "below"
    if low > upper:
        return "above"
    if low > lower and high < upper / classes:
        return "between"
    return ""


def _decision_verdict(series: _Series, law: _Law, reference_width_m: float):
    """One section under the decision rule: the individual risk's interval against the lines.
    Fewer than ``min_hits`` hits: [0, exact bound] (the bound covers the class's individual
    risk: exact in P(X:D), a plug-in in W), settled only below the lower line (``[0, ...]``
    never clears it from above; no second round needed); else
    the bootstrap interval, settled in any zone on two rounds in a row and under the tail
    guard. The risk's own interval is reported alongside (``low``, ``high``)."""
    rule, name = law.rule, series.name
    n, hits = int(np.sum(series.counted)), int(np.sum(series.hits))
    few = hits < rule.min_hits
    if few:  # [0, the exact bound]: the bootstrap of a handful of hits is not trusted
        estimate = _pooled(series, series.risks)
        low, high = 0.0, _exact_bound(series, law, reference_width_m)
    else:
        largest = _largest_release(series, law, reference_width_m)
        estimate, low, high = _interval(series, rule, largest_release=largest)
        low = None if low is None else max(0.0, low)
    ir, ir_low, ir_high = _individual_interval(series, law, reference_width_m)
    zone = "" if ir_low is None else decision_zone(ir_low, ir_high, rule, law.classes)
    share = _tail_share(series)
    guarded = not few and zone and share > TAIL_SHARE
    why = (
        f"individual risk {ir:.2g}/yr in [{_g(ir_low)}, {_g(ir_high)}] ({hits} hits in {n} "
        f"releases) vs the lines {rule.lower_line:g} and {rule.upper_line:g}/yr"
        + (
            f" (each of {law.classes} classes' share; low end at "
            f"{lower_end_level(rule, law.classes):.4g}, Bonferroni)"
            if law.classes > 1
            else ""
        )
        + (f": {zone}" if zone and not guarded else ": straddles a line" if not zone else "")
    )
    if guarded:
        why += f"; one batch carries {share:.0%} of the risk (the tail guard)"
        zone = ""
    ok = bool(zone)
    verdict = SectionVerdict(name, estimate, low, high, ok, why, share, zone, (ir, ir_low, ir_high))
    return verdict, ("bound" if few else "interval") if ok else "open"


def _individual_interval(series: _Series, law: _Law, reference_width_m: float):
    """(estimate, low, high) of the section's individual risk (per year): with fewer than
    ``min_hits`` hits ``[0, the exact bound]`` (the bootstrap of a handful of hits is not
    trusted), else the bootstrap interval, its low end at least 0 (a bootstrap-t low end
    below 0 says only that 0 is not excluded); low and high None with fewer than two
    batches. Under the decision rule with ``classes`` K > 1 the low end is the bootstrap's
    at the Bonferroni level ``1 - (1 - level) / K`` (:func:`lower_end_level`; ``K x
    resamples`` resamples, so its tail holds as many as the rule's), the high end stays
    at ``level``."""
    if int(np.sum(series.hits)) < law.rule.min_hits:
        bound = _exact_bound(series, law, reference_width_m, individual=True)
        return _pooled(series, series.individual), 0.0, bound
    largest = _largest_release(series, law, reference_width_m, individual=True)
    estimate, low, high = _interval(series, law.rule, series.individual, largest_release=largest)
    if low is None:
        return estimate, None, None
    if law.decision and law.classes > 1:
        level = lower_end_level(law.rule, law.classes)
        n_boot = law.rule.resamples * law.classes
        low = _interval(series, law.rule, series.individual, level, n_boot)[1]
    return estimate, max(0.0, low), high


def lower_end_level(rule: StopRule, classes: int) -> float:
    """The two-sided level whose low end the decision rule reads against a line for one of
    ``classes`` K classes: ``1 - (1 - level) / K`` (Bonferroni). Why only the low end
    (module docstring, ADR 0017): a claim read off the classes' *high* ends ("below", the
    high side of "between") is wrong only if some class j whose true risk exceeds its share
    ``line / K`` has its high end below it (the total above the line needs such a j), one
    class's miss: ``1 - level`` (one-sided: half of it for the bootstrap) with no
    correction; a claim read off a *low* end ("above", the low side of "between") is wrong
    if ANY class's low end clears the line while the total does not: a union over the K
    classes, ``K`` times one class's miss without the correction."""
    return 1.0 - (1.0 - rule.level) / int(classes)


def _g(value) -> str:
    return "?" if value is None else f"{value:.2g}"


def _tail_share(series: _Series) -> float:
    """The largest batch's share of the summed batch risks (each batch's risk times its
    releases: its part of the pooled estimate); 0 when the sum is 0."""
    parts = series.releases * series.risks
    total = float(np.sum(parts))
    return float(np.max(parts)) / total if total > 0 else 0.0


def _pooled(series: _Series, values: np.ndarray) -> float:
    """The releases-weighted mean of a per-batch series (per year): the pooled estimate."""
    weights = series.releases
    return float(np.sum(weights * values) / np.sum(weights)) if values.size else 0.0


def _interval(
    series: _Series,
    rule: StopRule,
    values: np.ndarray | None = None,
    level: float | None = None,
    n_boot: int | None = None,
    largest_release: float | None = None,
):
    """(estimate, low, high) of the section's risk (per year; ``values``: another per-batch
    series, the individual risk): the releases-weighted mean of the batch values and the
    QRA's interval over the batches (``segment_bootstrap``, at ``level`` with ``n_boot``
    resamples: the rule's by default; its upper end at least the safe-side bound of
    ``largest_release``, :func:`_largest_release`); low and high None with fewer than two
    batches."""
    weights = series.releases
    values = series.risks if values is None else values
    estimate = _pooled(series, values)
    if values.size < 2:
        return estimate, None, None
    low, high = segment_bootstrap(
        [(weights, values)],
        [[0]],
        n_boot=rule.resamples if n_boot is None else n_boot,
        seed=0,
        level=rule.level if level is None else level,
        largest_release=None if largest_release is None else [largest_release],
    )
    if not (math.isfinite(low[0]) and math.isfinite(high[0])):
        return estimate, None, None
    return estimate, float(low[0]), float(high[0])


def _round_verdict(law: _Law, releases, n_releases, verdicts, floor) -> StopVerdict:
    """Stop when every section converged or every release is done; the reason says why."""
    if law.decision:
        return _decision_round_verdict(law, releases, n_releases, verdicts)
    rule = law.rule
    verdict = StopVerdict(False, "", releases, verdicts, floor)
    largest_relative = verdict.max_relative_half_width
    spread = (
        f"largest +-{largest_relative:.1%} of those wider than {floor:g}/yr"
        if largest_relative is not None
        else "none wider"
    )
    pending = [v.section for v in verdicts if not v.converged]
    if not pending:
        reason = (
            f"converged after {releases} releases: every section's {rule.level:.0%} CI within "
            f"+-{rule.relative:.0%} on two rounds in a row ({spread}) or below "
            f"{rule.absolute:g}/yr"
        )
        return dataclasses.replace(verdict, stop=True, reason=reason)
    if releases >= n_releases:
        reason = (
            f"all {n_releases} releases; {len(verdicts) - len(pending)} of {len(verdicts)} "
            f"sections within +-{rule.relative:.0%} or below {rule.absolute:g}/yr ({spread})"
        )
        return dataclasses.replace(verdict, stop=True, reason=reason)
    reason = f"not converged at {releases} releases: {', '.join(pending[:5])}"
    return dataclasses.replace(verdict, reason=reason)


def settled_summary(verdicts: Sequence[SectionVerdict]) -> str:
    """How many sections each criterion settled, e.g. ``"2 below, 1 negligible, 1 open"``."""
    tally: dict[str, int] = {}
    for v in verdicts:
        key = v.settled_by if v.converged and v.settled_by else "open"
        tally[key] = tally.get(key, 0) + 1
    return ", ".join(f"{count} {key}" for key, count in sorted(tally.items()))


#: How a stop by the decision rule labels its estimates (ADR 0017, "Stopped estimates").
CONDITIONAL_NOTE = (
    "the risk estimates are conditional on stopping here (pulled away from the lines, not "
    "unbiased): the zone is what the rule guarantees"
)


def _decision_round_verdict(law: _Law, releases, n_releases, verdicts) -> StopVerdict:
    """The decision rule's stop: every section's individual risk clear of the lines."""
    rule = law.rule
    verdict = StopVerdict(False, "", releases, verdicts, 0.0)
    lines = f"the lines {rule.lower_line:g} and {rule.upper_line:g}/yr"
    share = f" (each of {law.classes} classes' share)" if law.classes > 1 else ""
    tally = settled_summary(verdicts)
    pending = [v.section for v in verdicts if not v.converged]
    if not pending:
        reason = (
            f"settled by the decision rule after {releases} releases: every section's "
            f"individual risk {rule.level:.0%} CI clear of {lines}{share} ({tally}); "
            f"{CONDITIONAL_NOTE}"
        )
        conditional = [
            dataclasses.replace(v, conditional=True, why=f"{v.why} ({CONDITIONAL_NOTE})")
            for v in verdicts
        ]
        return dataclasses.replace(verdict, stop=True, reason=reason, sections=conditional)
    if releases >= n_releases:
        reason = f"all {n_releases} releases; decision rule: {tally} against {lines}{share}"
        return dataclasses.replace(verdict, stop=True, reason=reason)
    reason = f"not settled at {releases} releases (decision rule: {tally}): " + ", ".join(
        pending[:5]
    )
    return dataclasses.replace(verdict, reason=reason)
