"""The risk history: a section's QRA as it was, with the versions of the inputs it came from."""

from __future__ import annotations

from django.db import models

from risk.analyses.models import Analysis
from risk.sites.models import MagnitudeFrequencyTable, Site, TrailSection

__all__ = ["RiskSnapshot"]


class RiskSnapshot(models.Model):
    """A section's risk in one configuration at one time, and the versions it came from.

    Written when an analysis finishes and when a scheduled re-run recomputes the risk after a
    magnitude-frequency or vulnerability change (risk.qra.snapshots.risk_snapshots_write), so that
    engineers can compare a section's risk before and after.
    """

    site = models.ForeignKey(Site, on_delete=models.CASCADE, related_name="risk_snapshots")
    section = models.ForeignKey(
        TrailSection, on_delete=models.CASCADE, related_name="risk_snapshots"
    )
    fragmentation = models.BooleanField()
    fences = models.BooleanField()
    analysis = models.ForeignKey(
        Analysis,
        null=True,
        blank=True,
        on_delete=models.SET_NULL,
        related_name="+",
        help_text="The done analysis whose reach probabilities were used.",
    )
    mf_table = models.ForeignKey(
        MagnitudeFrequencyTable,
        null=True,
        blank=True,
        on_delete=models.SET_NULL,
        related_name="+",
    )
    mf_table_version = models.PositiveIntegerField(
        null=True, blank=True, help_text="Version of the magnitude-frequency table used."
    )
    vulnerability_version = models.CharField(max_length=64, blank=True)
    scenario_fingerprints = models.JSONField(
        default=dict,
        blank=True,
        help_text="{scenario id: input fingerprint} of the scenarios used.",
    )
    total_risk = models.FloatField(help_text="Annual probability of loss of life (1/yr).")
    ci_low = models.FloatField(null=True, blank=True, help_text="95 % CI, low (1/yr).")
    ci_high = models.FloatField(null=True, blank=True, help_text="95 % CI, high (1/yr).")
    breakdown = models.JSONField(
        default=list, blank=True, help_text="Per volume class, as in the QRA response."
    )
    reason = models.CharField(max_length=200, blank=True, help_text="Why it was written.")
    created = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["section", "created", "id"]
        indexes = [models.Index(fields=["section", "created"], name="risk_snapshot_section")]

    def __str__(self) -> str:
        return f"{self.section} risk {self.total_risk:.3g}/yr ({self.created:%Y-%m-%d %H:%M})"
