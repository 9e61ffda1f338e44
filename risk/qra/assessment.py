"""The QRA of a site computed from its stored inputs, in a fixed number of queries.

It reads the site's latest *done* analysis (its SectionReach rows), the *active*
magnitude-frequency table and the vulnerabilities as they are now (N_i and V may be revised
without re-simulating), and applies the pure arithmetic of ``risk.qra.engine`` and
``risk.qra.uncertainty``. Both the selectors that serve the QRA (``risk.qra.selectors``) and the
service that stores it as risk history (``risk.qra.snapshots``) call it: a write never goes
through the read layer.
"""

from __future__ import annotations

import math
from collections import defaultdict
from collections.abc import Iterable
from typing import Any, NamedTuple

import numpy as np
from django.db.models import Q

from risk.analyses.fingerprints import vulnerability_version
from risk.analyses.models import Analysis, SectionReach
from risk.core.jsonkeys import json_keys
from risk.core.parameters import (
    harm_thresholds,
    qra_settings,
    reach_settings,
    stored_reach_settings,
)
from risk.qra import engine
from risk.qra.acceptability import acceptability, lines_of
from risk.qra.exposure import (
    DEFAULT_TRIPS_PER_YEAR,
    fatal_event_probability,
    persons_in_strip,
    presence_probability,
)
from risk.qra.uncertainty import (
    bounded_interval,
    exact_upper,
    resolved,
    segment_bootstrap,
    stratified_upper,
)
from risk.sites.models import (
    MagnitudeFrequencyRow,
    Site,
    TrailSection,
    VolumeClass,
    Vulnerability,
)

__all__ = [
    "CONFIGURATIONS",
    "DEFAULT_VULNERABILITY",
    "QUANTITIES",
    "RISK_UNITS",
    "CiBatch",
    "ClassBounds",
    "QraInputs",
    "acceptability_add",
    "block_diameter_m",
    "chunk_class_risks",
    "chunk_class_series",
    "class_bound",
    "class_bounds",
    "exposure_settings",
    "lower_bound_classes",
    "qra_header",
    "section_entry",
    "site_assessment",
    "stratified_sample",
    "vulnerability_function",
]

#: V used for a volume class without any vulnerability row: conservative (every hit fatal).
DEFAULT_VULNERABILITY = 1.0
#: (fragmentation, fences) of the four configurations of every analysis.
CONFIGURATIONS = [(False, False), (True, False), (False, True), (True, True)]
#: The sums that get an interval and a bound (ADR 0013): the risk (all visitors, the exposure
#: law's), the individual risk (one person, what the 1e-4 / 1e-6 /yr criteria refer to) and
#: the PLL (expected fatalities per year). The risk's fields are ``ci_low``, ``ci_high``,
#: ``upper_bound``; the others' are prefixed with their name (``individual_risk_ci_low``).
QUANTITIES = ("risk", "individual_risk", "expected_fatalities")


def vulnerability_function(rows: list[Vulnerability]):
    """V(f) of one class: the row whose range [fragments_min, fragments_max] holds f; else the
    row with the largest fragments_min <= f; else the smallest range; no row: 1 (conservative)."""
    rows = sorted(rows, key=lambda r: r.fragments_min)
    if not rows:
        return DEFAULT_VULNERABILITY

    def v(fragments: int) -> float:
        below = None
        for row in rows:
            if row.fragments_min <= fragments and (
                row.fragments_max is None or fragments <= row.fragments_max
            ):
                return row.value
            if row.fragments_min <= fragments:
                below = row
        return (below or rows[0]).value

    return v


class QraInputs:
    """Everything the QRA of a site needs, read in a fixed number of queries."""

    def __init__(
        self,
        site: Site,
        sections: list[TrailSection] | None = None,
        analysis: Analysis | None = None,
    ):
        """``analysis``: a done analysis of ``site`` whose reaches are used (default: the
        latest done one, the analysis the map and the API show)."""
        self.site = site
        self.analysis: Analysis | None = (
            analysis if analysis is not None else site.analyses.latest_done()
        )
        # every section of the site is loaded: the widest widths are read from its reaches
        self._all_sections = sections is None
        self.sections = (
            sections if sections is not None else list(site.trail_sections.order_by("name", "id"))
        )
        self.classes: list[VolumeClass] = list(site.volume_classes.order_by("order"))
        self.table = site.mf_tables.active()
        self.frequency: dict[int, float] = {}
        if self.table is not None:
            self.frequency = {
                row.volume_class_id: row.annual_frequency
                for row in MagnitudeFrequencyRow.objects.filter(table=self.table)
            }
        vulnerability_rows: dict[int, list[Vulnerability]] = defaultdict(list)
        self.vulnerability_rows = list(Vulnerability.objects.filter(site=site))
        for row in self.vulnerability_rows:
            vulnerability_rows[row.volume_class_id].append(row)
        self.vulnerability = {
            vc.pk: vulnerability_function(vulnerability_rows.get(vc.pk, [])) for vc in self.classes
        }
        # the exposure law and the trips of one person, as the site says now
        self.settings = qra_settings(site.parameters)
        self.largest_vulnerability = {
            vc.pk: max(
                (row.value for row in vulnerability_rows.get(vc.pk, [])),
                default=DEFAULT_VULNERABILITY,
            )
            for vc in self.classes
        }
        # (section id, class id, fragmentation, fences) -> SectionReach
        self.reaches: dict[tuple[int, int, bool, bool], SectionReach] = {}
        # (class id, fragmentation, fences) -> largest mean width W_f, f >= 1 (m), over EVERY
        # section of the site, whatever sections this view shows (``load_reaches``)
        self._widest: dict[tuple[int, bool, bool], float] = {}
        # set by ``load_reaches`` when only some sections were loaded (a Q of configurations)
        self._other_widths: Q | None = None

    def widest_width(self, vc: VolumeClass, fragmentation: bool, fences: bool) -> float:
        """The plug-in width W (m) of the exact bounds (``class_bounds``): the largest mean
        affected width W_f (f >= 1) of ``vc`` in this configuration at ANY section of the site
        (not only the sections loaded: a one-section view bounds as the site view does), at
        least the diameter of its largest block. A plug-in, not a bound: a mean width seen is
        an estimate (ADR 0013)."""
        self._load_other_widths()
        return max(block_diameter_m(vc), self._widest.get((vc.pk, fragmentation, fences), 0.0))

    def _note_widths(self, class_id: int, fragmentation: bool, fences: bool, widths) -> None:
        key = (class_id, fragmentation, fences)
        seen = [float(w) for f, w in (widths or {}).items() if int(f) >= 1]
        self._widest[key] = max([self._widest.get(key, 0.0), *seen])

    def load_reaches(self, configurations: Iterable[tuple[bool, bool]]) -> None:
        if self.analysis is None:
            return
        configurations = list(configurations)
        condition = Q()
        for fragmentation, fences in configurations:
            condition |= Q(scenario__fragmentation=fragmentation, scenario__fences=fences)
        queryset = (
            SectionReach.objects.filter(condition, scenario__analysis=self.analysis)
            .select_related("scenario")
            .defer(
                "scenario__parameters",
                "scenario__error",
                "scenario__trajectories",
                "scenario__deposit_summary",
                "scenario__stop_rule",
            )
        )
        restricted = len(self.sections) < 50
        if restricted:
            queryset = queryset.filter(section__in=[s.pk for s in self.sections])
        for reach in queryset:
            s = reach.scenario
            self.reaches[(reach.section_id, s.volume_class_id, s.fragmentation, s.fences)] = reach
            self._note_widths(s.volume_class_id, s.fragmentation, s.fences, reach.mean_width)
        if restricted and not self._all_sections:
            # the other sections' widths: read by ``widest_width`` when a bound needs them
            self._other_widths = condition

    def _load_other_widths(self) -> None:
        """The widest widths over every section of the site: one query (widths only), made
        once, by a view of some sections only, when a bound first needs them."""
        condition, self._other_widths = self._other_widths, None
        if condition is None:
            return
        widths = SectionReach.objects.filter(condition, scenario__analysis=self.analysis)
        for class_id, fragmentation, fences, mean_width in widths.values_list(
            "scenario__volume_class_id", "scenario__fragmentation", "scenario__fences", "mean_width"
        ):
            self._note_widths(class_id, fragmentation, fences, mean_width)

    def class_vulnerability(self, vc: VolumeClass, reach: SectionReach | None, section):
        """V of a class on a section: the class/f table, or with ``vulnerability_law``
        "energy" the energy law's V_f of the reach (1, conservative, for an analysis stored
        before the energy sums)."""
        if self.settings["vulnerability_law"] != "energy":
            return self.vulnerability[vc.pk]
        if reach is None:
            return DEFAULT_VULNERABILITY
        by_fragments = engine.energy_vulnerability_by_fragments(
            reach.chunk_reach or [], section.person_width_m
        )
        return by_fragments or DEFAULT_VULNERABILITY

    def class_inputs(self, section, fragmentation, fences):
        """[(VolumeClass, ClassInput, SectionReach or None)] of one section and configuration."""
        rows = []
        for vc in self.classes:
            reach = self.reaches.get((section.pk, vc.pk, fragmentation, fences))
            rows.append(
                (
                    vc,
                    engine.ClassInput(
                        label=vc.label,
                        annual_frequency=self.frequency.get(vc.pk, 0.0),
                        distribution=reach.distribution if reach else {},
                        widths=reach.mean_width if reach else {},
                        vulnerability=self.class_vulnerability(vc, reach, section),
                        exposure_cap=self.settings["exposure_cap"],
                    ),
                    reach,
                )
            )
        return rows


def block_diameter_m(vc: VolumeClass) -> float:
    """Diameter (m) of the sphere of the class's largest representative volume."""
    largest = max(float(v) for v in vc.representative_volumes)
    return 2.0 * (3.0 * largest / (4.0 * math.pi)) ** (1.0 / 3.0)


class ClassBounds(NamedTuple):
    """What :func:`class_bounds` returns (per year, each dict keyed by ``QUANTITIES``)."""

    hits: int
    n_releases: int
    bounds: dict[str, float]
    largest_release: dict[str, float]


def class_bounds(
    inputs: QraInputs,
    vc: VolumeClass,
    reach: SectionReach | None,
    section,
    fragmentation: bool,
    fences: bool,
) -> ClassBounds:
    """(hits, releases, {quantity: upper bound per year}, {quantity: the most one release adds
    to it, per year}) of one class at one section (ADR 0013).

    ``hits``: the releases that reached the section with f >= 1 fragments; ``p = N_i x
    p_95(hits, n)``, ``p_95`` the one-sided 95 % exact (Clopper-Pearson) upper bound on P(X:D).
    With ``max V`` the class's largest vulnerability (1 without rows, or with the energy law)
    and ``W`` the plug-in width (below), the bounds of the ``QUANTITIES`` are

    - risk: ``p x p_fatal(W, max V)``, ``p_fatal`` the site's exposure law
      (``risk.qra.exposure.fatal_event_probability``, increasing in W and V);
    - individual risk: ``p x max V x p_presence(W)`` (``presence_probability``, one person
      walking ``trips_per_year`` times);
    - PLL: ``p x max V x E[persons in the strip](W)`` (``persons_in_strip``).

    Each quantity is ``N_i sum_f P_f g(W_f, V_f) <= N_i P(X:D) max_f g(W_f, V_f)`` with g
    increasing in W and V: the bound is exact in P(X:D) and a *plug-in* in W. ``W`` is the
    largest of the section's own largest mean width and the class's widest mean width in this
    configuration over every section of the site, at least its block's diameter
    (``QraInputs.widest_width``): the same for a section whatever view shows it, and for a
    section never reached (no width of its own) the widest seen anywhere.

    Under a stratified allocation (batches with ``hits`` and ``effective``, ADR 0017) the
    hits are the releases counted one by one and ``p_95`` the bound safe under any
    allocation, ``risk.qra.uncertainty.stratified_upper(hits, sum of effective)``.

    ``largest_release``: ``N_i g(W, max V) / n`` at the same plug-in W (n the releases, or
    the summed effective sample under a stratified allocation: the most one weighted release
    counts), what one release can add to the pooled estimate: the weight of the safe-side
    upper end (``risk.qra.uncertainty.safe_upper``, ADR 0013).
    """
    n = int(reach.n_releases) if reach is not None else 0
    hits = int(round(n * float(reach.reach_probability))) if reach is not None else 0
    stratified = stratified_sample(reach)
    if stratified is not None:
        hits = stratified[0]
    frequency = float(inputs.frequency.get(vc.pk, 0.0))
    if frequency <= 0.0:
        return ClassBounds(hits, n, dict.fromkeys(QUANTITIES, 0.0), dict.fromkeys(QUANTITIES, 0.0))
    seen = [float(w) for f, w in ((reach.mean_width or {}) if reach else {}).items() if int(f) >= 1]
    width = max([inputs.widest_width(vc, fragmentation, fences), *seen])
    # the energy law's V_f are at most 1; the table's at most its largest row
    largest_v = (
        1.0
        if inputs.settings["vulnerability_law"] == "energy"
        else inputs.largest_vulnerability[vc.pk]
    )
    flow, person, speed = (
        section.visitors_per_day,
        section.person_width_m,
        section.walking_speed_kmh,
    )
    fatal = fatal_event_probability(
        flow, width, person, speed, largest_v, inputs.settings["exposure_cap"]
    )
    presence = presence_probability(inputs.settings["trips_per_year"], width, person, speed)
    p = exact_upper(hits, n) if stratified is None else stratified_upper(*stratified)
    harm = {
        "risk": float(fatal),
        "individual_risk": largest_v * float(presence),
        "expected_fatalities": largest_v * float(persons_in_strip(flow, width, person, speed)),
    }
    releases = float(n if stratified is None else stratified[1])
    return ClassBounds(
        hits,
        n,
        {q: frequency * p * g for q, g in harm.items()},
        {q: frequency * g / releases if releases > 0 else 0.0 for q, g in harm.items()},
    )


def stratified_sample(reach: SectionReach | None) -> tuple[int, float] | None:
    """(releases reaching, counted one by one; the summed effective sample size) of a
    section reached under a stratified allocation (its batches carry ``hits`` and
    ``effective``, ADR 0017); None for a proportional one."""
    entries = [e for e in (reach.chunk_reach or []) if e.get("n")] if reach is not None else []
    if not entries or "effective" not in entries[0]:
        return None
    return (
        int(sum(int(e.get("hits", 0)) for e in entries)),
        float(sum(float(e["effective"]) for e in entries)),
    )


def class_bound(
    inputs: QraInputs,
    vc: VolumeClass,
    reach: SectionReach | None,
    section,
    fragmentation: bool,
    fences: bool,
) -> tuple[int, int, float]:
    """(hits, releases, upper bound per year) of the risk of one class at one section: the
    risk's part of :func:`class_bounds` (exact in P(X:D), a plug-in in W; ADR 0013)."""
    hits, n, bounds, _ = class_bounds(inputs, vc, reach, section, fragmentation, fences)
    return hits, n, bounds["risk"]


def _linear_in_width(function, *args) -> tuple[float, float]:
    """(value at W = 0, slope per m) of a function of the affected width linear in it (the
    persons in the strip, the presence probability below its cap): two calls, checked."""
    first, *rest = args  # the width is the second argument
    at_zero = float(function(first, 0.0, *rest))
    return at_zero, float(function(first, 1.0, *rest)) - at_zero


def chunk_class_series(
    reach: SectionReach | None,
    class_input: engine.ClassInput,
    section,
    trips_per_year: float = DEFAULT_TRIPS_PER_YEAR,
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Per chunk of ``reach`` (in chunk order): its releases and, for each of ``QUANTITIES``,
    the class's value (per year) computed from that chunk alone, vectorised over the chunks.

    It is the arithmetic of ``risk.qra.engine.class_risk`` (Eq. 4.22/4.23, the exposure law of
    ``risk.qra.exposure.fatal_event_probability``; the individual risk with
    ``presence_probability``) and ``engine.expected_fatalities`` applied to each chunk's own
    P_f(X/D) and W_f; ``tests/risk/qra/test_qra_selectors.py`` checks it against the engine
    chunk by chunk. The individual risk and the PLL are linear in the chunk's sums (counts and
    width sums), so their releases-weighted mean over the chunks is the pooled value. Only
    the confidence intervals use it: the point estimates are always the engine's on the
    pooled chunks.
    """
    entries = [e for e in (reach.chunk_reach or []) if e.get("n")] if reach is not None else []
    if not entries:
        return np.zeros(0), {q: np.zeros(0) for q in QUANTITIES}
    fragments = sorted({int(f) for e in entries for f in e.get("counts", {}) if int(f) >= 1})
    n = np.array([float(e["n"]) for e in entries])
    if not fragments:
        return n, {q: np.zeros(len(entries)) for q in QUANTITIES}
    column = {f: j for j, f in enumerate(fragments)}
    counts = np.zeros((len(entries), len(fragments)))
    width_sums = np.zeros_like(counts)
    for k, entry in enumerate(entries):
        for f, c in entry.get("counts", {}).items():
            if int(f) >= 1:
                counts[k, column[int(f)]] = c
        for f, w in entry.get("width_sum", {}).items():
            if int(f) >= 1:
                width_sums[k, column[int(f)]] = w
    probability = counts / n[:, None]
    width = np.divide(width_sums, counts, out=np.zeros_like(counts), where=counts > 0)
    v = np.array([engine.vulnerability_of(class_input.vulnerability, f) for f in fragments])
    flow, person, speed = (
        section.visitors_per_day,
        section.person_width_m,
        section.walking_speed_kmh,
    )
    fatal = fatal_event_probability(flow, width, person, speed, v, class_input.exposure_cap)
    persons_0, persons_slope = _linear_in_width(persons_in_strip, flow, person, speed)
    presence_0, presence_slope = _linear_in_width(
        presence_probability, trips_per_year, person, speed
    )
    presence = np.minimum(1.0, presence_0 + presence_slope * width)
    weighted = class_input.annual_frequency * probability
    return n, {
        "risk": (weighted * fatal).sum(axis=1),
        "individual_risk": (weighted * v * presence).sum(axis=1),
        "expected_fatalities": (weighted * v * (persons_0 + persons_slope * width)).sum(axis=1),
    }


def chunk_class_risks(
    reach: SectionReach | None, class_input: engine.ClassInput, section
) -> tuple[np.ndarray, np.ndarray]:
    """Per chunk of ``reach``: its releases and the class risk (per year) from that chunk
    alone: the risk's series of :func:`chunk_class_series`."""
    n, series = chunk_class_series(reach, class_input, section)
    return n, series["risk"]


def _estimate(entry: dict, quantity: str) -> float:
    if quantity == "risk":
        return float(entry.get("risk", entry.get("total_risk", 0.0)) or 0.0)
    return float(entry.get(quantity) or 0.0)


class CiBatch:
    """Collects the classes' batch series and fills the intervals and bounds of the entries
    (classes, section totals, site totals) in one joint resampling (ADR 0013).

    Every entry gets ``hits``, ``n_releases``, ``ci_low``, ``ci_high``, ``upper_bound`` (of the
    risk, per year) and ``bounded`` (true when nothing was seen: the value to show is "<
    upper_bound"), and the same 95 % interval and bound of its individual risk
    (``individual_risk_ci_low``, ``individual_risk_ci_high``, ``individual_risk_upper_bound``)
    and of its PLL (``expected_fatalities_ci_low``, ...), and ``unresolved_parts``. The
    bootstrap (``uncertainty.segment_bootstrap``) resamples the batches of the resolved parts
    (at least ``MIN_HITS`` hits and two batches), the same draws for every class and every
    quantity, each class with all its batches; its upper end is at least the
    safe-side bound of the sum (``uncertainty.safe_upper``: the largest one-release
    contribution of its resolved parts, ``class_bounds``), which a right-skewed sum of rare
    hits needs.
    The upper end of a sum is then that plus the exact bound of every part with fewer than
    ``MIN_HITS`` hits (``uncertainty.bounded_interval``: a bootstrap over batches that saw a
    handful of hits or none understates the tail; the exact bounds, a union bound, keep the
    sum on the safe side).
    """

    def __init__(self):
        # per part: (releases per batch, {quantity: value per batch})
        self.parts: list[tuple[np.ndarray, dict[str, np.ndarray]]] = []
        # per part: (hits, releases, {quantity: exact bound}, batches)
        self.facts: list[tuple[int, int, dict[str, float], int]] = []
        # per part: {quantity: the most one release adds to its estimate}
        self.largest: list[dict[str, float]] = []
        self.groups: list[tuple[dict, list[int]]] = []

    def part(
        self, n: np.ndarray, series, hits: int, releases: int, bounds, largest_release=None
    ) -> int:
        """Add one class at one section; returns its index (for ``group``). ``series``,
        ``bounds`` and ``largest_release``: {quantity: batch values}, {quantity: exact bound}
        and {quantity: the most one release adds, ``class_bounds``} (a quantity left out adds
        nothing; no ``largest_release``: the bootstrap's upper end alone), or the risk's alone
        (an array and floats)."""
        if not isinstance(series, dict):
            series = {"risk": np.asarray(series)}
        if not isinstance(bounds, dict):
            bounds = {"risk": float(bounds)}
        if largest_release is not None and not isinstance(largest_release, dict):
            largest_release = {"risk": float(largest_release)}
        series = {q: np.asarray(series.get(q, np.zeros(len(n)))) for q in QUANTITIES}
        bounds = {q: float(bounds.get(q, 0.0)) for q in QUANTITIES}
        largest = {q: float((largest_release or {}).get(q, 0.0)) for q in QUANTITIES}
        self.parts.append((np.asarray(n), series))
        self.facts.append((int(hits), int(releases), bounds, len(n)))
        self.largest.append(largest)
        return len(self.parts) - 1

    def group(self, entry: dict, parts: list[int]) -> None:
        """``entry`` (a class, a section or the site) is the sum of ``parts``."""
        self.groups.append((entry, list(parts)))

    def run(self) -> None:
        if not self.groups:
            return
        # one resampling for every quantity: quantity k's parts are at k * len(parts) + j.
        # A group's interval resamples its resolved parts alone; the unresolved ones (fewer
        # than MIN_HITS hits, or one batch) add their exact bound to the upper end and >= 0 to
        # the low end (bounded_interval): the bootstrap-t of a part seen 3 times in 100
        # batches put a risk's upper end at 5.3e3 /yr (avaGar), and a few-hit part cannot
        # be trusted to lift a low end either (``unresolved_parts`` counts them)
        count = len(self.parts)
        series = [(n, values[q]) for q in QUANTITIES for n, values in self.parts]
        solved = [
            [j for j in parts if resolved(self.facts[j][0], self.facts[j][3])]
            for _, parts in self.groups
        ]
        groups = [
            [k * count + j for j in parts] for k in range(len(QUANTITIES)) for parts in solved
        ]
        # an unresolved part (few hits, one batch) is bounded by its exact bound instead
        largest = [
            part[q] if resolved(fact[0], fact[3]) else 0.0
            for q in QUANTITIES
            for part, fact in zip(self.largest, self.facts, strict=True)
        ]
        low, high = segment_bootstrap(series, groups, largest_release=largest)
        width = len(self.groups)
        for k, quantity in enumerate(QUANTITIES):
            for g, (entry, parts) in enumerate(self.groups):
                facts = [
                    (h, r, bounds[quantity], m)
                    for h, r, bounds, m in (self.facts[j] for j in parts)
                ]
                shown = bounded_interval(
                    _estimate(entry, quantity),
                    facts,
                    low[k * width + g],
                    high[k * width + g],
                )
                if quantity == "risk":
                    entry.update(shown)
                    entry["unresolved_parts"] = len(parts) - len(solved[g])
                    continue
                entry[f"{quantity}_ci_low"] = shown["ci_low"]
                entry[f"{quantity}_ci_high"] = shown["ci_high"]
                entry[f"{quantity}_upper_bound"] = shown["upper_bound"]


def section_entry(
    inputs: QraInputs,
    section,
    fragmentation: bool,
    fences: bool,
    batch: CiBatch | None = None,
    parts_out: list[int] | None = None,
) -> dict[str, Any]:
    """One section's breakdown; with ``batch``, its classes' batch series are queued for the
    intervals and bounds (of the risk, the individual risk and the PLL: ``CiBatch``) and, with
    ``parts_out``, their indices in ``batch`` are appended to it (the site total's interval
    sums them). A class whose block is above ``fragment_budget x harm_volume_m3`` has
    ``lower_bound`` true (``lower_bound_classes``)."""
    rows = inputs.class_inputs(section, fragmentation, fences)
    trips = inputs.settings["trips_per_year"]
    result = engine.section_risk([ci for _, ci, _ in rows], section, trips)
    lower_bound = set(lower_bound_classes(inputs))
    classes = []
    section_parts: list[int] = []
    for (vc, class_input, reach), row in zip(rows, result.classes, strict=True):
        entry = {
            "volume_class": vc.pk,
            "label": vc.label,
            "annual_frequency": inputs.frequency.get(vc.pk),
            "vulnerability": row.vulnerability,
            "reach_probability": row.reach_probability,
            "exposure": row.exposure,
            "risk": row.risk,
            "individual_risk": row.individual_risk,
            "expected_fatalities": engine.expected_fatalities([class_input], section),
            "ci_low": None,
            "ci_high": None,
            "lower_bound": vc.label in lower_bound,
            "n_releases": reach.n_releases if reach else 0,
            "distribution": json_keys(reach.distribution) if reach else {},
            "widths": json_keys(reach.mean_width) if reach else {},
        }
        classes.append(entry)
        if batch is not None:
            n, series = chunk_class_series(reach, class_input, section, trips)
            index = batch.part(
                n, series, *class_bounds(inputs, vc, reach, section, fragmentation, fences)
            )
            batch.group(entry, [index])
            section_parts.append(index)
    entry = {
        "section_id": section.pk,
        "name": section.name,
        "visitors_per_day": section.visitors_per_day,
        "person_width_m": section.person_width_m,
        "walking_speed_kmh": section.walking_speed_kmh,
        "total_risk": result.total,
        "ci_low": None,
        "ci_high": None,
        "individual_risk": result.individual_risk,
        "expected_fatalities": engine.expected_fatalities([ci for _, ci, _ in rows], section),
        "classes": classes,
        # a class's scenario stopped by the decision rule: its numbers are conditional on
        # stopping there (ADR 0017 point 8), and so is every reading of the sum
        "conditional_on_stopping": any(
            reach is not None and stopped_on_decision(reach.scenario) for _, _, reach in rows
        ),
    }
    if batch is not None and section_parts:
        # the classes share their batch indices (the same releases): one joint resampling
        batch.group(entry, section_parts)
        if parts_out is not None:
            parts_out.extend(section_parts)
    return entry


def stopped_on_decision(scenario) -> bool:
    """Whether the decision rule stopped ``scenario`` (its stored verdicts say so)."""
    return any(v.get("conditional_on_stopping") for v in (scenario.verdicts or []))


def acceptability_add(entries: list[dict], site: Site) -> None:
    """Give each entry (a section or site total, its intervals filled) ``acceptability``:
    where its individual-risk interval lies against the site's lines
    (``risk.qra.acceptability``). A section entry's ``lower_bound`` (a class a fragment
    budget biases low) is filled from its classes, the site total's from every section."""
    lines = lines_of(site.parameters)
    for entry in entries:
        if "classes" in entry:
            entry["lower_bound"] = any(c.get("lower_bound") for c in entry["classes"])
        entry["acceptability"] = acceptability(entry, lines)


def lower_bound_classes(inputs: QraInputs) -> list[str]:
    """Labels of the classes whose numbers are lower bounds: with ``fragment_budget`` K >= 1
    (the site's parameters), the harmful fragments of a block above ``K x harm_volume_m3`` fly
    as bundles, one path and one width for many, so its P(X:D), W and risk are biased low
    (ADR 0010, "No fragment budget by default"). Empty without a budget (the default)."""
    parameters = inputs.site.parameters or {}
    budget = int(parameters.get("fragment_budget", 0) or 0)
    if budget < 1:
        return []
    harm_volume, _harm_energy = harm_thresholds(parameters)
    return [
        vc.label
        for vc in inputs.classes
        if max(float(v) for v in vc.representative_volumes) > budget * harm_volume
    ]


def qra_header(inputs: QraInputs) -> dict[str, Any]:
    """What every QRA answer starts with: the site, the analysis and the versions its numbers
    come from, their unit and laws, and ``lower_bound_classes`` (``lower_bound_classes``: the
    classes a fragment budget makes lower bounds of; show them as such)."""
    analysis = inputs.analysis
    return {
        "site_id": inputs.site.pk,
        "analysis_id": analysis.pk if analysis else None,
        "analysis_finished": analysis.finished if analysis else None,
        "stale": inputs.site.stale,
        "mf_table": {"id": inputs.table.pk, "version": inputs.table.version}
        if inputs.table
        else None,
        "versions": _versions(inputs),
        "unit": RISK_UNITS[inputs.settings["exposure_cap"]],
        "exposure": exposure_settings(inputs),
        "lower_bound_classes": lower_bound_classes(inputs),
    }


#: What ``total_risk`` / ``risk`` estimate under each exposure law (all visitors, per year).
RISK_UNITS = {
    "poisson": "annual frequency of events killing at least one visitor, all visitors (1/yr)",
    "thesis": "annual probability of loss of life, thesis Eq. 4.22/4.23 (1/yr)",
}


def exposure_settings(inputs: QraInputs) -> dict[str, Any]:
    """The laws behind the numbers, for the API and the report: the exposure cap and the trips
    of one person (the site's now), the width law and hit height (the analysis's scenarios)."""
    scenarios = {reach.scenario.pk: reach.scenario for reach in inputs.reaches.values()}
    reach_laws = sorted(
        {tuple(stored_reach_settings(s.parameters).items()) for s in scenarios.values()}, key=str
    )
    return {
        **inputs.settings,
        "reach": [dict(law) for law in reach_laws] or [reach_settings(inputs.site.parameters)],
    }


def _versions(inputs: QraInputs) -> dict[str, Any]:
    """The versions of the inputs this QRA came from (no extra query): the analysis, the MF
    table version, the vulnerability fingerprint and the scenarios' input fingerprints."""
    scenarios = {reach.scenario.pk: reach.scenario for reach in inputs.reaches.values()}
    return {
        "analysis_id": inputs.analysis.pk if inputs.analysis else None,
        "mf_table_version": inputs.table.version if inputs.table else None,
        "vulnerability_version": vulnerability_version(rows=inputs.vulnerability_rows),
        "scenarios": [
            {
                "id": s.pk,
                "volume_class": s.volume_class_id,
                "fragmentation": s.fragmentation,
                "fences": s.fences,
                "input_fingerprint": s.input_fingerprint,
                "reused_from": s.reused_from_id,
            }
            for s in sorted(
                scenarios.values(),
                key=lambda s: (s.volume_class_id, s.fragmentation, s.fences, s.pk),
            )
        ],
    }


def site_assessment(
    *,
    site: Site,
    fragmentation: bool,
    fences: bool,
    with_ci: bool = True,
    analysis: Analysis | None = None,
) -> dict:
    """The QRA of every trail section of ``site`` in one configuration (thesis table 5.4).

    ``total_risk`` is the sum of the sections' risks (per year), with its 95 % interval
    ``ci_low``/``ci_high`` and bound (``CiBatch``: the joint bootstrap of the batches plus the
    exact bounds of the few-hit classes; None with ``with_ci=False``); ``individual_risk`` and
    ``expected_fatalities`` likewise (``individual_risk_ci_low``, ...). Every section and the
    total carry ``acceptability``: where that individual-risk interval lies against the site's
    lines (``risk.qra.acceptability``; ``"unknown"`` with ``with_ci=False``). ``analysis``: a
    done analysis of the site (default: the latest). Query count: constant (7).
    """
    inputs = QraInputs(site, analysis=analysis)
    inputs.load_reaches([(fragmentation, fences)])
    batch = CiBatch() if with_ci else None
    site_parts: list[int] = []
    sections = [
        section_entry(inputs, section, fragmentation, fences, batch, site_parts)
        for section in inputs.sections
    ]
    total: dict[str, Any] = {
        "total_risk": math.fsum(s["total_risk"] for s in sections),
        "ci_low": None,
        "ci_high": None,
        # one person walking every section trips_per_year times
        "individual_risk": math.fsum(s["individual_risk"] for s in sections),
        "expected_fatalities": math.fsum(s["expected_fatalities"] for s in sections),
    }
    if batch is not None:
        if site_parts:
            batch.group(total, site_parts)
        batch.run()
    total["lower_bound"] = any(c["lower_bound"] for s in sections for c in s["classes"])
    total["conditional_on_stopping"] = any(s["conditional_on_stopping"] for s in sections)
    acceptability_add([*sections, total], inputs.site)
    return {
        **qra_header(inputs),
        "configuration": {"fragmentation": fragmentation, "fences": fences},
        **total,
        "sections": sections,
    }
