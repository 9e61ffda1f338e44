"""The admin of the risk domain: thin; validation is the models' ``clean()`` and the validators
the services use; writes that need more than one row go through ``risk.services``.

Geometries are edited as text (EWKT such as ``SRID=2056;LINESTRING(...)`` or GeoJSON, which
is WGS84 unless it names a crs): no web map widget, the admin works offline.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from django import forms
from django.conf import settings
from django.contrib import admin, messages
from django.contrib.gis.geos import GEOSGeometry
from django.core.exceptions import ValidationError
from django.db.models import Count, Q
from django.utils.html import format_html

from . import rasters, services, validators
from .fields import SiteGeometryField, SiteLineStringField, SitePointField, SitePolygonField
from .models import (
    Analysis,
    Chunk,
    Fence,
    MagnitudeFrequencyRow,
    MagnitudeFrequencyTable,
    Scenario,
    Site,
    SourceArea,
    Status,
    TrailSection,
    VolumeClass,
    Vulnerability,
)

GEOMETRY_HELP = (
    "EWKT with its SRID, e.g. SRID=2056;LINESTRING(2600010 1200020, 2600110 1200022), or "
    "GeoJSON (WGS84 unless it has a crs). Transformed to the site's CRS; must be valid and lie "
    "inside the DEM extent."
)


_TYPE_NAMES = {
    "LINESTRING": "LineString",
    "POINT": "Point",
    "POLYGON": "Polygon",
    "MULTIPOLYGON": "MultiPolygon",
}


class GeometryTextField(forms.CharField):
    """A geometry typed as EWKT or GeoJSON in a plain textarea."""

    widget = forms.Textarea(attrs={"rows": 4, "cols": 80})

    def __init__(self, *args, geom_type=None, srid=None, **kwargs):
        kwargs.setdefault("help_text", GEOMETRY_HELP)
        for key in ("max_length", "max_geom_collections"):  # GeoDjango's form-field options
            kwargs.pop(key, None)
        self.geom_type = geom_type or "GEOMETRY"
        super().__init__(*args, **kwargs)

    def prepare_value(self, value):
        if isinstance(value, GEOSGeometry):
            return value.ewkt
        return value

    def to_python(self, value):
        value = super().to_python(value)
        if value in self.empty_values:
            return None
        try:
            geom = validators.parse_geometry(value.strip(), label="geometry")
        except ValidationError as exc:
            raise ValidationError(exc.messages) from exc
        if self.geom_type != "GEOMETRY" and geom.geom_type.upper() != self.geom_type.upper():
            raise ValidationError(
                f"geometry: a {geom.geom_type} was given; expected "
                f"{_TYPE_NAMES.get(self.geom_type, self.geom_type)}."
            )
        return geom

    def has_changed(self, initial, data):
        if isinstance(initial, GEOSGeometry):
            initial = initial.ewkt
        return super().has_changed(initial, data)


GEOMETRY_TEXT = {
    klass: {"form_class": GeometryTextField}
    for klass in (SiteGeometryField, SiteLineStringField, SitePointField, SitePolygonField)
}


class GeometryTextAdmin(admin.ModelAdmin):
    formfield_overrides = GEOMETRY_TEXT


# --------------------------------------------------------------------------------------------
# Site
# --------------------------------------------------------------------------------------------


def _save_upload(upload, field: str) -> Path:
    """Write an uploaded raster to a server-side temporary file (checked there, then copied
    into storage by the service). Refuses files above ROCKRISK_MAX_RASTER_BYTES unread."""
    limit = int(getattr(settings, "ROCKRISK_MAX_RASTER_BYTES", rasters.DEFAULT_MAX_BYTES))
    if upload.size > limit:
        raise ValidationError(
            {field: f"{field}: the file is {upload.size} bytes, above the limit of {limit} bytes."}
        )
    handle, name = tempfile.mkstemp(suffix=".tif", prefix=f"rockrisk-{field}-")
    with os.fdopen(handle, "wb") as out:
        for piece in upload.chunks():
            out.write(piece)
    return Path(name)


class SiteAddForm(forms.ModelForm):
    dem = forms.FileField(
        help_text="DEM GeoTIFF: one band, projected CRS in metres, square cells, nodata set."
    )
    landcover = forms.FileField(
        required=False, help_text="Optional land-cover GeoTIFF on the DEM's grid (integer codes)."
    )
    slug = forms.SlugField(required=False, help_text="Default: from the name.")

    class Meta:
        model = Site
        fields = ["name", "slug", "description", "dem", "landcover", "parameters", "is_synthetic"]

    def clean(self):
        cleaned = super().clean()
        validators.site_parameters(cleaned.get("parameters"))
        self.temporary_paths: dict[str, Path] = {}
        try:
            for field in ("dem", "landcover"):
                upload = cleaned.get(field)
                if upload:
                    self.temporary_paths[field] = _save_upload(upload, field)
            if "dem" in self.temporary_paths:
                meta = rasters.read_dem_metadata(self.temporary_paths["dem"])
                if "landcover" in self.temporary_paths:
                    rasters.read_landcover_metadata(self.temporary_paths["landcover"], meta)
        except ValidationError:
            self.remove_temporary_files()
            raise
        return cleaned

    def _post_clean(self):
        # the instance is built by services.site_create, not from the upload
        pass

    def remove_temporary_files(self) -> None:
        for path in getattr(self, "temporary_paths", {}).values():
            path.unlink(missing_ok=True)


class VolumeClassInlineFormSet(forms.BaseInlineFormSet):
    """The site's classes together: contiguous, non-overlapping (the services' rule)."""

    def clean(self):
        super().clean()
        classes = []
        for form in self.forms:
            if not hasattr(form, "cleaned_data") or not form.cleaned_data:
                continue
            data = form.cleaned_data
            if data.get("DELETE"):
                if form.instance.pk and form.instance.scenarios.exists():
                    raise ValidationError(
                        f"Volume class {form.instance.label!r} is used by an analysis and cannot "
                        f"be deleted."
                    )
                continue
            if data.get("lower_m3") is None:
                continue
            classes.append((data.get("label"), data["lower_m3"], data.get("upper_m3")))
        validators.volume_classes_contiguous(classes)


class VolumeClassInline(admin.TabularInline):
    model = VolumeClass
    formset = VolumeClassInlineFormSet
    fields = ["order", "label", "lower_m3", "upper_m3", "representative_volumes"]
    extra = 0


@admin.register(Site)
class SiteAdmin(GeometryTextAdmin):
    list_display = [
        "name",
        "slug",
        "srid",
        "cell_size",
        "width",
        "height",
        "is_synthetic",
        "stale",
        "last_analysis",
    ]
    search_fields = ["name", "slug"]
    actions = ["analyse_site"]
    readonly_fields = [
        "srid",
        "dem",
        "landcover",
        "extent_text",
        "cell_size",
        "width",
        "height",
        "transform",
        "stale",
        "created",
        "updated",
    ]
    fields = ["name", "slug", "description", "parameters", "is_synthetic"] + readonly_fields

    def get_form(self, request, obj=None, change=False, **kwargs):
        if obj is None:
            kwargs["form"] = SiteAddForm
            kwargs["fields"] = SiteAddForm.Meta.fields
        return super().get_form(request, obj, change=change, **kwargs)

    def get_fields(self, request, obj=None):
        return SiteAddForm.Meta.fields if obj is None else self.fields

    def get_readonly_fields(self, request, obj=None):
        return [] if obj is None else self.readonly_fields

    def get_inlines(self, request, obj):
        return [VolumeClassInline] if obj is not None else []

    def save_form(self, request, form, change):
        if change:
            return super().save_form(request, form, change)
        form.save_m2m = lambda: None
        try:
            data = form.cleaned_data
            return services.site_create(
                name=data["name"],
                slug=data.get("slug") or None,
                description=data.get("description", ""),
                dem_path=form.temporary_paths["dem"],
                landcover_path=form.temporary_paths.get("landcover"),
                parameters=data.get("parameters") or {},
                is_synthetic=data.get("is_synthetic", False),
            )
        finally:
            form.remove_temporary_files()

    def save_model(self, request, obj, form, change):
        if change:
            editable = {"name", "description", "parameters", "is_synthetic"}
            services.site_update(
                site=obj, **{f: getattr(obj, f) for f in form.changed_data if f in editable}
            )

    @admin.display(description="extent (m)")
    def extent_text(self, obj):
        if obj.extent is None:
            return "-"
        xmin, ymin, xmax, ymax = obj.extent.extent
        return f"x {xmin:.1f}..{xmax:.1f}, y {ymin:.1f}..{ymax:.1f} (EPSG:{obj.srid})"

    @admin.display(description="last analysis")
    def last_analysis(self, obj):
        analysis = obj.analyses.order_by("-created", "-id").first()
        return str(analysis.status) if analysis else "-"

    @admin.action(description="Analyse site (every volume class x fragmentation x fences)")
    def analyse_site(self, request, queryset):
        for site in queryset:
            try:
                analysis = services.analysis_start(site=site, user=request.user)
            except ValidationError as exc:
                self.message_user(request, f"{site}: {' '.join(exc.messages)}", messages.ERROR)
                continue
            self.message_user(
                request,
                f"{site}: analysis {analysis.pk} requested ({analysis.scenarios.count()} "
                f"scenarios).",
                messages.SUCCESS,
            )


# --------------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------------


class VolumeClassForm(forms.ModelForm):
    class Meta:
        model = VolumeClass
        fields = ["site", "order", "label", "lower_m3", "upper_m3", "representative_volumes"]

    def clean(self):
        cleaned = super().clean()
        site = cleaned.get("site")
        if site is not None and cleaned.get("lower_m3") is not None:
            others = VolumeClass.objects.filter(site=site).exclude(pk=self.instance.pk)
            validators.volume_classes_contiguous(
                [(o.label, o.lower_m3, o.upper_m3) for o in others]
                + [(cleaned.get("label"), cleaned["lower_m3"], cleaned.get("upper_m3"))]
            )
        return cleaned


@admin.register(VolumeClass)
class VolumeClassAdmin(admin.ModelAdmin):
    form = VolumeClassForm
    list_display = ["label", "site", "order", "lower_m3", "upper_m3", "representative_volumes"]
    list_filter = ["site"]
    ordering = ["site", "order"]


class MagnitudeFrequencyRowInline(admin.TabularInline):
    model = MagnitudeFrequencyRow
    fields = ["volume_class", "annual_frequency"]
    extra = 0

    def formfield_for_foreignkey(self, db_field, request, **kwargs):
        if db_field.name == "volume_class":
            table_id = request.resolver_match.kwargs.get("object_id")
            if table_id:
                kwargs["queryset"] = VolumeClass.objects.filter(site__mf_tables=table_id)
        return super().formfield_for_foreignkey(db_field, request, **kwargs)


@admin.register(MagnitudeFrequencyTable)
class MagnitudeFrequencyTableAdmin(admin.ModelAdmin):
    inlines = [MagnitudeFrequencyRowInline]
    list_display = ["site", "version", "is_active", "created", "created_by", "note"]
    list_filter = ["site", "is_active"]
    readonly_fields = ["version", "is_active", "created", "created_by"]
    fields = ["site", "note"] + readonly_fields
    actions = ["activate"]

    def save_model(self, request, obj, form, change):
        if not change:
            obj.version = services.mf_next_version(site=obj.site)
            obj.created_by = request.user
        obj.full_clean()
        obj.save()

    @admin.action(description="Activate (the version the QRA uses)")
    def activate(self, request, queryset):
        if queryset.values("site").distinct().count() != queryset.count():
            self.message_user(request, "Select at most one table per site.", messages.ERROR)
            return
        for table in queryset:
            services.mf_table_activate(table=table)
            self.message_user(request, f"{table} activated.", messages.SUCCESS)


@admin.register(Vulnerability)
class VulnerabilityAdmin(admin.ModelAdmin):
    list_display = ["volume_class", "site", "fragments_min", "fragments_max", "value"]
    list_filter = ["site"]


@admin.register(TrailSection)
class TrailSectionAdmin(GeometryTextAdmin):
    list_display = ["name", "site", "visitors_per_day", "person_width_m", "walking_speed_kmh"]
    list_filter = ["site"]
    search_fields = ["name"]


@admin.register(Fence)
class FenceAdmin(GeometryTextAdmin):
    list_display = ["name", "site", "height_m", "capacity_kj"]
    list_filter = ["site"]
    search_fields = ["name"]


@admin.register(SourceArea)
class SourceAreaAdmin(GeometryTextAdmin):
    list_display = ["name", "site", "weight"]
    list_filter = ["site"]
    search_fields = ["name"]


# --------------------------------------------------------------------------------------------
# Runs: read-only, with progress
# --------------------------------------------------------------------------------------------


def _progress_bar(done: int, total: int) -> str:
    fraction = done / total if total else 0.0
    return format_html(
        '<progress value="{}" max="{}"></progress> {} / {} chunks ({}%)',
        done,
        total or 1,
        done,
        total,
        f"{100 * fraction:.0f}",
    )


class ReadOnlyAdmin(admin.ModelAdmin):
    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False


class ScenarioInline(admin.TabularInline):
    model = Scenario
    fields = [
        "volume_class",
        "fragmentation",
        "fences",
        "n_releases",
        "seed",
        "status",
        "progress_bar",
        "elapsed_s",
        "error",
    ]
    readonly_fields = fields
    extra = 0
    can_delete = False
    show_change_link = True

    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False

    @admin.display(description="progress")
    def progress_bar(self, obj):
        return _progress_bar(obj.chunks_done, obj.chunks_total)


@admin.register(Analysis)
class AnalysisAdmin(ReadOnlyAdmin):
    list_display = [
        "id",
        "site",
        "status",
        "progress_bar",
        "created",
        "started",
        "finished",
        "requested_by",
    ]
    list_filter = ["status", "site"]
    inlines = [ScenarioInline]
    readonly_fields = [
        "site",
        "status",
        "progress_bar",
        "requested_by",
        "mf_table",
        "created",
        "started",
        "finished",
        "error",
    ]
    fields = readonly_fields

    def get_queryset(self, request):
        return (
            super()
            .get_queryset(request)
            .select_related("site", "requested_by")
            .annotate(
                n_chunks=Count("scenarios__chunks"),
                n_done=Count("scenarios__chunks", filter=Q(scenarios__chunks__status=Status.DONE)),
            )
        )

    @admin.display(description="progress")
    def progress_bar(self, obj):
        return _progress_bar(getattr(obj, "n_done", 0), getattr(obj, "n_chunks", 0))


class ChunkInline(admin.TabularInline):
    model = Chunk
    fields = [
        "index",
        "release_start",
        "n_releases",
        "status",
        "attempts",
        "worker",
        "elapsed_s",
        "error",
    ]
    readonly_fields = fields
    extra = 0
    can_delete = False

    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False


@admin.register(Scenario)
class ScenarioAdmin(ReadOnlyAdmin):
    list_display = [
        "id",
        "analysis",
        "volume_class",
        "fragmentation",
        "fences",
        "status",
        "progress_bar",
        "elapsed_s",
    ]
    list_filter = ["status", "fragmentation", "fences", "site"]
    inlines = [ChunkInline]
    readonly_fields = [
        "analysis",
        "site",
        "volume_class",
        "fragmentation",
        "fences",
        "n_releases",
        "seed",
        "chunk_size",
        "parameters",
        "status",
        "progress_bar",
        "started",
        "finished",
        "elapsed_s",
        "error",
    ]
    fields = readonly_fields

    def get_queryset(self, request):
        return super().get_queryset(request).select_related("analysis", "volume_class")

    @admin.display(description="progress")
    def progress_bar(self, obj):
        return _progress_bar(obj.chunks_done, obj.chunks_total)
