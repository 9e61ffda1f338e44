"""Inventories of rockfall events and magnitude-frequency fits (models).

An ``Inventory`` is what was observed on a site over an observation period: rockfall events
(``InventoryEvent``: date or date range, detached volume, source, optional IBSD), the measured
fragments of each event's deposit (``DepositFragment``: the RBSD), and the blocks intercepted by
fences (``FenceInterception``). Rows arrive through ``risk.inventory.preview`` and
``risk.inventory.accepting`` (file upload with a preview). A ``MagnitudeFrequencyFit`` is the
power law N(>V) = a V^-b fitted to accepted inventories (``risk.inventory.fitting``,
``risk.inventory.mf_fit``); accepting it creates a new ``MagnitudeFrequencyTable`` version.

Geometries in the site's SRID (``risk.fields``).
"""

from __future__ import annotations

from django.conf import settings
from django.core.exceptions import ValidationError
from django.core.validators import MinValueValidator
from django.db import models
from django.db.models import F, Q

from risk.fields import SitePointField
from risk.inventory.validators import check_period

__all__ = [
    "DepositFragment",
    "FenceInterception",
    "Inventory",
    "InventoryEvent",
    "MagnitudeFrequencyFit",
]

DAYS_PER_YEAR = 365.25
#: The article's area-volume law of deposited fragments, V = 0.453 * A^1.494 (A m2, V m3).
MEASURED = "measured"


def observation_years(start, end) -> float:
    """Length of the observation period start..end, both days included (years of 365.25 d)."""
    return ((end - start).days + 1) / DAYS_PER_YEAR


class Inventory(models.Model):
    """The rockfall record of a site over an observation period."""

    site = models.ForeignKey("risk.Site", on_delete=models.CASCADE, related_name="inventories")
    name = models.CharField(max_length=200)
    observation_start = models.DateField(
        help_text="First day of the observation period (events are complete from this date)."
    )
    observation_end = models.DateField(
        help_text="Last day of the observation period (not in the future)."
    )
    notes = models.TextField(blank=True)
    accepted = models.BooleanField(
        default=False,
        help_text="True once an upload into it was accepted; only accepted inventories are fitted.",
    )
    accepted_at = models.DateTimeField(null=True, blank=True)
    accepted_by = models.ForeignKey(
        settings.AUTH_USER_MODEL, null=True, blank=True, on_delete=models.SET_NULL, related_name="+"
    )
    created = models.DateTimeField(auto_now_add=True)

    class Meta:
        ordering = ["site", "-observation_end", "name"]
        verbose_name_plural = "inventories"
        constraints = [
            models.UniqueConstraint(fields=["site", "name"], name="inventory_unique_name"),
            models.CheckConstraint(
                condition=Q(observation_end__gte=F("observation_start")),
                name="inventory_period_ordered",
            ),
        ]

    def __str__(self) -> str:
        return f"{self.name} ({self.observation_start}..{self.observation_end})"

    @property
    def observation_years(self) -> float:
        """Observation period (years)."""
        return observation_years(self.observation_start, self.observation_end)

    def clean(self) -> None:
        check_period(self.observation_start, self.observation_end)


class InventoryEvent(models.Model):
    """One rockfall event: when, how much detached, from where."""

    inventory = models.ForeignKey(Inventory, on_delete=models.CASCADE, related_name="events")
    label = models.CharField(
        max_length=100, help_text="Identifier in the inventory (deposit fragments refer to it)."
    )
    date_start = models.DateField(help_text="Date of the event, or first day of its range.")
    date_end = models.DateField(help_text="Same as date_start, or last day of the range.")
    volume_m3 = models.FloatField(
        validators=[MinValueValidator(0.0)], help_text="Detached volume (m3, > 0)."
    )
    source = models.ForeignKey(
        "risk.SourceArea",
        null=True,
        blank=True,
        on_delete=models.SET_NULL,
        related_name="inventory_events",
        help_text="The source area it fell from, if known.",
    )
    source_point = SitePointField(
        null=True, blank=True, help_text="Detachment point in the site's SRID (m), if known."
    )
    ibsd = models.JSONField(
        null=True,
        blank=True,
        help_text="In-situ block size distribution: list of block volumes (m3, each > 0).",
    )
    notes = models.TextField(blank=True)

    class Meta:
        ordering = ["inventory", "date_start", "label"]
        constraints = [
            models.UniqueConstraint(fields=["inventory", "label"], name="event_unique_label"),
            models.CheckConstraint(condition=Q(volume_m3__gt=0), name="event_volume_gt_0"),
            models.CheckConstraint(
                condition=Q(date_end__gte=F("date_start")), name="event_dates_ordered"
            ),
        ]

    def __str__(self) -> str:
        when = str(self.date_start)
        if self.date_end != self.date_start:
            when += f"..{self.date_end}"
        return f"{self.label} ({when}, {self.volume_m3:g} m3)"


class DepositFragment(models.Model):
    """A fragment of an event's deposit (one entry of the RBSD)."""

    event = models.ForeignKey(InventoryEvent, on_delete=models.CASCADE, related_name="fragments")
    geom = SitePointField(help_text="Position in the site's SRID (m).")
    volume_m3 = models.FloatField(
        validators=[MinValueValidator(0.0)], help_text="Fragment volume (m3, > 0)."
    )
    measured_area_m2 = models.FloatField(
        null=True,
        blank=True,
        validators=[MinValueValidator(0.0)],
        help_text="Measured plan area (m2, > 0) when the volume was derived from it.",
    )
    volume_law = models.CharField(
        max_length=100,
        default=MEASURED,
        help_text="'measured', or the area-volume law used, e.g. 'V = 0.453 * A^1.494' "
        "(A m2, V m3).",
    )

    class Meta:
        ordering = ["event", "-volume_m3"]
        constraints = [
            models.CheckConstraint(condition=Q(volume_m3__gt=0), name="fragment_volume_gt_0"),
            models.CheckConstraint(
                condition=Q(measured_area_m2__isnull=True) | Q(measured_area_m2__gt=0),
                name="fragment_area_gt_0",
            ),
        ]

    def __str__(self) -> str:
        return f"{self.volume_m3:g} m3 fragment of {self.event.label}"


class FenceInterception(models.Model):
    """Blocks found in a fence over an observation period (optionally of a volume range)."""

    site = models.ForeignKey(
        "risk.Site", on_delete=models.CASCADE, related_name="fence_interceptions"
    )
    inventory = models.ForeignKey(
        Inventory,
        null=True,
        blank=True,
        on_delete=models.CASCADE,
        related_name="fence_interceptions",
        help_text="The inventory it was uploaded into (its fits count these blocks).",
    )
    fence = models.ForeignKey("risk.Fence", on_delete=models.CASCADE, related_name="interceptions")
    observation_start = models.DateField(help_text="First day the fence was watched.")
    observation_end = models.DateField(help_text="Last day (the count date).")
    blocks = models.PositiveIntegerField(help_text="Number of blocks intercepted (>= 0).")
    volume_class = models.ForeignKey(
        "risk.VolumeClass",
        null=True,
        blank=True,
        on_delete=models.SET_NULL,
        related_name="+",
        help_text="The blocks' volume class, or give volume_min_m3/volume_max_m3.",
    )
    volume_min_m3 = models.FloatField(
        null=True, blank=True, help_text="Smallest block volume of the count (m3, >= 0)."
    )
    volume_max_m3 = models.FloatField(
        null=True, blank=True, help_text="Largest block volume of the count (m3); empty = open."
    )
    notes = models.TextField(blank=True)

    class Meta:
        ordering = ["site", "fence", "observation_start"]
        constraints = [
            models.CheckConstraint(condition=Q(blocks__gte=0), name="interception_blocks_gte_0"),
            models.CheckConstraint(
                condition=Q(observation_end__gte=F("observation_start")),
                name="interception_period_ordered",
            ),
            models.CheckConstraint(
                condition=Q(volume_min_m3__isnull=True) | Q(volume_min_m3__gte=0),
                name="interception_volume_min_gte_0",
            ),
            models.CheckConstraint(
                condition=Q(volume_max_m3__isnull=True)
                | Q(volume_min_m3__isnull=True)
                | Q(volume_max_m3__gt=F("volume_min_m3")),
                name="interception_volume_range_ordered",
            ),
        ]

    def __str__(self) -> str:
        return f"{self.blocks} blocks in {self.fence} ({self.observation_start}..)"

    @property
    def observation_years(self) -> float:
        return observation_years(self.observation_start, self.observation_end)

    def volume_range(self) -> tuple[float, float | None] | None:
        """(lower, upper) of the blocks' volumes (m3; upper None = open), or None if unknown."""
        if self.volume_class_id is not None:
            return self.volume_class.lower_m3, self.volume_class.upper_m3
        if self.volume_min_m3 is not None:
            return self.volume_min_m3, self.volume_max_m3
        return None

    def clean(self) -> None:
        if self.fence_id and self.site_id and self.fence.site_id != self.site_id:
            raise ValidationError({"fence": "The fence belongs to another site."})
        if self.volume_class_id and self.site_id and self.volume_class.site_id != self.site_id:
            raise ValidationError({"volume_class": "The volume class belongs to another site."})


class MagnitudeFrequencyFit(models.Model):
    """N(>V) = a V^-b fitted to a site's inventories, and the N_i it gives per volume class."""

    site = models.ForeignKey("risk.Site", on_delete=models.CASCADE, related_name="mf_fits")
    inventories = models.ManyToManyField(Inventory, related_name="mf_fits")
    a = models.FloatField(
        help_text="a of N(>V) = a V^-b: annual frequency of events > 1 m3 (events/yr)."
    )
    b = models.FloatField(help_text="b, the exponent (dimensionless, > 0): maximum likelihood.")
    b_standard_error = models.FloatField(help_text="Standard error of b (dimensionless).")
    v_min_m3 = models.FloatField(
        help_text="Completeness volume V_min (m3): only events >= V_min were fitted."
    )
    n_events = models.PositiveIntegerField(help_text="Events >= V_min used in the fit.")
    n_events_total = models.PositiveIntegerField(
        default=0, help_text="Events available (all volumes, fence blocks included)."
    )
    observation_years = models.FloatField(
        help_text="Observation period of the inventories (years); fence counts carry their own."
    )
    ls_a = models.FloatField(
        null=True, blank=True, help_text="a of the least-squares fit in log-log space (events/yr)."
    )
    ls_b = models.FloatField(
        null=True, blank=True, help_text="b of the least-squares fit in log-log space."
    )
    volumes = models.JSONField(
        default=list,
        help_text="The fitted sample: [[volume m3, observation years of its record], ...].",
    )
    class_frequencies = models.JSONField(
        default=list,
        help_text="Per volume class: {'volume_class': id, 'label', 'lower_m3', 'upper_m3', "
        "'annual_frequency' (N_i, events/yr)}.",
    )
    note = models.TextField(blank=True)
    created_by = models.ForeignKey(
        settings.AUTH_USER_MODEL, null=True, blank=True, on_delete=models.SET_NULL, related_name="+"
    )
    created = models.DateTimeField(auto_now_add=True)
    accepted_table = models.ForeignKey(
        "risk.MagnitudeFrequencyTable",
        null=True,
        blank=True,
        on_delete=models.SET_NULL,
        related_name="fits",
        help_text="The table version created when the fit was accepted.",
    )

    class Meta:
        ordering = ["site", "-created", "-id"]
        verbose_name = "magnitude-frequency fit"
        constraints = [
            models.CheckConstraint(condition=Q(a__gt=0), name="mf_fit_a_gt_0"),
            models.CheckConstraint(condition=Q(b__gt=0), name="mf_fit_b_gt_0"),
            models.CheckConstraint(condition=Q(v_min_m3__gt=0), name="mf_fit_v_min_gt_0"),
            models.CheckConstraint(condition=Q(observation_years__gt=0), name="mf_fit_years_gt_0"),
        ]

    def __str__(self) -> str:
        return (
            f"{self.site} fit N(>V) = {self.a:.3g} V^-{self.b:.3f} "
            f"(+/- {self.b_standard_error:.3f})"
        )
