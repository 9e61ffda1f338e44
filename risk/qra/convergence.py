"""The stop rule's verdict: stop simulating a scenario once its risk is known well enough.

Pure functions, no Django (ADR 0011; the rule's parameters and rounds: ``risk.core.rounds``).
A scenario runs in rounds of releases (the first ``min_releases``, then doubling up to
``n_releases``). After each round, for every trail
section, its contribution to the section's risk, ``R = N_i sum_f P_f(X/D) P_f(T/X) V_f``
(Eq. 4.22 for this class and configuration), is estimated per batch of releases and its
``level`` bootstrap confidence interval computed over the batches (``risk.qra.uncertainty``).
The scenario has *converged* when, for every section,

- the interval's half-width is at most ``max(relative * R, absolute)`` (per year), or
- no release reached the section so far and the rule-of-three bound on its risk,
  ``N_i (3 / n) max_f V_f P(T/X)(W_ref)`` (the 95 % upper bound of a probability never
  observed in n trials, times the largest exposure and vulnerability a reach could bring,
  ``W_ref`` the widest affected width seen in the scenario, at least the block's diameter),
  is at most ``absolute``.

Every decision reads whole rounds (a fixed set of releases, the same whatever the workers):
the same inputs stop at the same release, bit for bit. When N_i is unknown (no active
magnitude-frequency row) only the relative criterion applies.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from risk.analyses.reach import combine_counts, int_keys, reach_distribution
from risk.core.rounds import StopRule
from risk.qra.engine import ClassInput, Vulnerability, class_risk, vulnerability_of
from risk.qra.exposure import SectionLike, exposure
from risk.qra.uncertainty import bootstrap_ci

__all__ = ["SectionVerdict", "StopVerdict", "stop_verdict"]


@dataclass(frozen=True)
class SectionVerdict:
    """One section's state after a round: risk (per year), its interval, the criterion met."""

    section: str
    risk: float
    low: float | None
    high: float | None
    converged: bool
    why: str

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


def _batch_risk(
    batch: Mapping, frequency: float, vulnerability: Vulnerability, section: SectionLike
) -> float:
    distribution, widths = reach_distribution(batch["counts"], batch["width_sum"])
    return class_risk(
        ClassInput(
            label="batch",
            annual_frequency=frequency,
            distribution=distribution,
            widths=widths,
            vulnerability=vulnerability,
        ),
        section,
    ).risk


def stop_verdict(
    *,
    rule: StopRule,
    releases: int,
    n_releases: int,
    sections: Sequence[tuple[str, SectionLike, Sequence[Mapping]]],
    annual_frequency: float | None,
    vulnerability: Vulnerability,
    block_diameter_m: float,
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

    Returns
    -------
    StopVerdict
        ``stop`` when every section converged or all releases are done.
    """
    last = releases >= n_releases
    if last and not (rule.enabled and sections and releases > 0):
        return StopVerdict(True, f"all {n_releases} releases", releases, [])
    if not rule.enabled:
        return StopVerdict(False, "the stop rule is off", releases, [])
    if releases < min(rule.min_releases, n_releases):
        return StopVerdict(False, f"{releases} of the first {rule.min_releases} releases", releases)
    if not sections:
        return StopVerdict(False, "no trail section to judge by: every release runs", releases)
    widest = float(block_diameter_m)
    for _, _, batches in sections:
        for batch in batches:
            counts = int_keys(batch["counts"])
            for f, w in int_keys(batch["width_sum"]).items():
                if f >= 1 and counts.get(f):
                    widest = max(widest, float(w) / counts[f])
    verdicts: list[SectionVerdict] = []
    frequency = float(annual_frequency) if annual_frequency is not None else 1.0
    for name, section, batches in sections:
        counts, _ = combine_counts((b["counts"], b["width_sum"]) for b in batches)
        n = sum(counts.values())
        reached = n - counts.get(0, 0)
        if reached == 0:
            worst = max(vulnerability_of(vulnerability, f) for f in (1, 10, 100, 1000)) * exposure(
                section.visitors_per_day,
                widest,
                section.person_width_m,
                section.walking_speed_kmh,
            )
            upper = frequency * (3.0 / max(n, 1)) * worst
            ok = annual_frequency is not None and upper <= rule.absolute
            verdicts.append(
                SectionVerdict(
                    name,
                    0.0,
                    0.0,
                    upper,
                    ok,
                    f"never reached in {n} releases; risk < {upper:.2g}/yr",
                )
            )
            continue
        values = np.array([_batch_risk(b, frequency, vulnerability, section) for b in batches])
        weights = np.array([float(b["n"]) for b in batches])
        ci = bootstrap_ci(values, weights, n_boot=rule.resamples, seed=0, level=rule.level)
        if ci.low is None:
            verdicts.append(SectionVerdict(name, ci.estimate, None, None, False, "one batch"))
            continue
        half = 0.5 * (ci.high - ci.low)
        floor = rule.absolute if annual_frequency is not None else 0.0
        target = max(rule.relative * ci.estimate, floor)
        ok = half <= target
        verdicts.append(
            SectionVerdict(
                name,
                ci.estimate,
                ci.low,
                ci.high,
                ok,
                f"CI half-width {half:.2g}/yr vs target {target:.2g}/yr",
            )
        )
    floor = rule.absolute if annual_frequency is not None else 0.0
    verdict = StopVerdict(False, "", releases, verdicts, floor)
    worst = verdict.max_relative_half_width
    widest = (
        f"largest +-{worst:.1%} of those wider than {floor:g}/yr"
        if worst is not None
        else "none wider"
    )
    pending = [v.section for v in verdicts if not v.converged]
    if not pending:
        reason = (
            f"converged after {releases} releases: every section's {rule.level:.0%} CI within "
            f"+-{rule.relative:.0%} ({widest}) or below {rule.absolute:g}/yr"
        )
        return dataclasses.replace(verdict, stop=True, reason=reason)
    if last:
        reason = (
            f"all {n_releases} releases; {len(verdicts) - len(pending)} of {len(verdicts)} "
            f"sections within +-{rule.relative:.0%} or below {rule.absolute:g}/yr ({widest})"
        )
        return dataclasses.replace(verdict, stop=True, reason=reason)
    reason = f"not converged at {releases} releases: {', '.join(pending[:5])}"
    return dataclasses.replace(verdict, reason=reason)
