"""The admin of the risk domain: thin; validation is the models' ``clean()`` and the validators
the services use; writes that need more than one row go through ``risk.services``.

Geometries are edited as text (EWKT such as ``SRID=2056;LINESTRING(...)`` or GeoJSON, which
is WGS84 unless it names a crs): no web map widget, the admin works offline.
"""

from __future__ import annotations

import os
import tempfile
import time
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
    limit = settings.ROCKRISK_MAX_RASTER_BYTES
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


# --------------------------------------------------------------------------------------------
# Inventories (upload with a preview) and magnitude-frequency fits (issue 6)
# --------------------------------------------------------------------------------------------

import secrets  # noqa: E402

from django.http import Http404, HttpResponseRedirect  # noqa: E402
from django.template.response import TemplateResponse  # noqa: E402
from django.urls import path as url_path  # noqa: E402
from django.urls import reverse  # noqa: E402
from django.utils.safestring import mark_safe  # noqa: E402

from . import inventory as inventory_services  # noqa: E402
from . import mf_fit  # noqa: E402
from .models import (  # noqa: E402
    DepositFragment,
    FenceInterception,
    Inventory,
    InventoryEvent,
    MagnitudeFrequencyFit,
)

_UPLOAD_SESSION_KEY = "risk-inventory-upload"


def _upload_folder() -> Path:
    folder = Path(tempfile.gettempdir()) / "rockrisk-inventory-uploads"
    folder.mkdir(exist_ok=True)
    return folder


def uploads_sweep(folder: Path, max_age_s: float, now: float | None = None) -> int:
    """Remove the files of ``folder`` last written more than ``max_age_s`` seconds ago (the
    previews nobody accepted). Returns how many were removed."""
    now = time.time() if now is None else now
    removed = 0
    for path in folder.iterdir():
        try:
            if path.is_file() and now - path.stat().st_mtime > max_age_s:
                path.unlink()
                removed += 1
        except FileNotFoundError:  # removed meanwhile by another request
            continue
    return removed


class InventoryUploadForm(forms.Form):
    file = forms.FileField(help_text="CSV, GeoJSON (.geojson) or GeoPackage (.gpkg).")
    kind = forms.ChoiceField(
        choices=[
            ("events", "Rockfall events"),
            ("fragments", "Deposit fragments"),
            ("fences", "Fence interception counts"),
        ]
    )
    epsg = forms.IntegerField(
        required=False,
        min_value=1,
        help_text="EPSG code of a CSV's x/y when it has no crs column (e.g. 2056).",
    )
    event = forms.ModelChoiceField(
        queryset=InventoryEvent.objects.none(),
        required=False,
        help_text="Fragments: the event they belong to, when the file has no 'event' column.",
    )
    area_coefficient = forms.FloatField(
        initial=mf_fit.AREA_VOLUME_COEFFICIENT,
        help_text="c of the area-volume law V = c * A^e (A m2, V m3) for fragments by area.",
    )
    area_exponent = forms.FloatField(
        initial=mf_fit.AREA_VOLUME_EXPONENT, help_text="e of the area-volume law."
    )

    def __init__(self, *args, inventory: Inventory, **kwargs):
        super().__init__(*args, **kwargs)
        self.fields["event"].queryset = inventory.events.all()

    def clean_file(self):
        upload = self.cleaned_data["file"]
        limit = settings.ROCKRISK_MAX_INVENTORY_BYTES
        if upload.size > limit:
            raise ValidationError(
                f"The file is {upload.size} bytes, above the limit of {limit} bytes."
            )
        suffix = Path(upload.name).suffix.lower()
        if suffix not in inventory_services.SUFFIXES:
            raise ValidationError(f"Unsupported file type {suffix!r}: use .csv, .geojson, .gpkg.")
        return upload


class InventoryEventInline(admin.TabularInline):
    model = InventoryEvent
    fields = ["label", "date_start", "date_end", "volume_m3", "source", "n_fragments"]
    readonly_fields = fields
    extra = 0
    show_change_link = True

    def has_add_permission(self, request, obj=None):
        return False

    @admin.display(description="fragments")
    def n_fragments(self, obj):
        return obj.fragments.count()


class FenceInterceptionInline(admin.TabularInline):
    model = FenceInterception
    fk_name = "inventory"
    fields = [
        "fence",
        "observation_start",
        "observation_end",
        "blocks",
        "volume_class",
        "volume_min_m3",
        "volume_max_m3",
    ]
    readonly_fields = fields
    extra = 0

    def has_add_permission(self, request, obj=None):
        return False


@admin.register(Inventory)
class InventoryAdmin(admin.ModelAdmin):
    list_display = [
        "name",
        "site",
        "observation_start",
        "observation_end",
        "n_events",
        "accepted",
        "accepted_at",
    ]
    list_filter = ["site", "accepted"]
    search_fields = ["name"]
    readonly_fields = ["accepted", "accepted_at", "accepted_by", "created"]
    fields = ["site", "name", "observation_start", "observation_end", "notes", *readonly_fields]
    inlines = [InventoryEventInline, FenceInterceptionInline]
    actions = ["fit_magnitude_frequency"]
    change_form_template = "admin/risk/inventory/change_form.html"

    @admin.display(description="events")
    def n_events(self, obj):
        return obj.events.count()

    def get_urls(self):
        view = self.admin_site.admin_view
        return [
            url_path(
                "<path:object_id>/upload/",
                view(self.upload_view),
                name="risk_inventory_upload",
            ),
            url_path(
                "<path:object_id>/upload/<str:token>/",
                view(self.preview_view),
                name="risk_inventory_preview",
            ),
            *super().get_urls(),
        ]

    def _inventory(self, request, object_id) -> Inventory:
        inventory = self.get_object(request, object_id)
        if inventory is None or not self.has_change_permission(request, inventory):
            raise Http404("No such inventory.")
        return inventory

    def upload_view(self, request, object_id):
        inventory = self._inventory(request, object_id)
        form = InventoryUploadForm(request.POST or None, request.FILES or None, inventory=inventory)
        if request.method == "POST" and form.is_valid():
            data = form.cleaned_data
            upload = data["file"]
            token = secrets.token_hex(16)
            suffix = Path(upload.name).suffix.lower()
            uploads_sweep(_upload_folder(), settings.ROCKRISK_UPLOAD_RETENTION_S)
            with (_upload_folder() / f"{token}{suffix}").open("wb") as out:
                for piece in upload.chunks():
                    out.write(piece)
            uploads = request.session.get(_UPLOAD_SESSION_KEY, {})
            uploads[token] = {
                "inventory": inventory.pk,
                "filename": Path(upload.name).name,
                "suffix": suffix,
                "kind": data["kind"],
                "epsg": data.get("epsg"),
                "event": data["event"].pk if data.get("event") else None,
                "law": [data["area_coefficient"], data["area_exponent"]],
            }
            request.session[_UPLOAD_SESSION_KEY] = uploads
            return HttpResponseRedirect(
                reverse("admin:risk_inventory_preview", args=[inventory.pk, token])
            )
        context = {
            **self.admin_site.each_context(request),
            "opts": self.model._meta,
            "original": inventory,
            "title": f"Upload into {inventory}",
            "form": form,
        }
        return TemplateResponse(request, "admin/risk/inventory/upload.html", context)

    def _preview(self, inventory: Inventory, token: str, upload: dict):
        stored = _upload_folder() / f"{token}{upload['suffix']}"
        named = stored.with_name(f"{token}-{Path(upload['filename']).name}")
        if not named.exists() and stored.exists():
            stored.rename(named)
        event = inventory.events.filter(pk=upload["event"]).first() if upload["event"] else None
        preview = inventory_services.inventory_preview(
            site=inventory.site,
            inventory=inventory,
            path=named,
            kind=upload["kind"],
            epsg=upload["epsg"],
            event=event,
            area_volume_law=tuple(upload["law"]),
        )
        preview.filename = upload["filename"]
        return preview, named

    def preview_view(self, request, object_id, token):
        inventory = self._inventory(request, object_id)
        uploads = request.session.get(_UPLOAD_SESSION_KEY, {})
        upload = uploads.get(token)
        if upload is None or upload["inventory"] != inventory.pk:
            raise Http404("No such upload (it was accepted already, or the session ended).")
        preview, stored = self._preview(inventory, token, upload)
        if request.method == "POST" and (
            "accept" in request.POST or "accept_valid" in request.POST
        ):
            try:
                saved = inventory_services.inventory_accept(
                    preview=preview,
                    accept_valid_rows="accept_valid" in request.POST,
                    user=request.user,
                )
            except ValidationError as exc:
                for message in exc.messages[:20]:
                    self.message_user(request, message, messages.ERROR)
            else:
                stored.unlink(missing_ok=True)
                uploads.pop(token, None)
                request.session[_UPLOAD_SESSION_KEY] = uploads
                skipped = len(preview.invalid_rows)
                self.message_user(
                    request,
                    f"{len(saved)} {preview.kind} stored from {preview.filename}"
                    + (f"; {skipped} rows with errors skipped" if skipped else "")
                    + f". Site {inventory.site} is marked stale.",
                    messages.SUCCESS,
                )
                return HttpResponseRedirect(
                    reverse("admin:risk_inventory_change", args=[inventory.pk])
                )
        headers = list(preview.rows[0].values) if preview.rows else []
        rows = [
            {
                "where": row.where,
                "cells": ["" if row.values.get(h) is None else row.values.get(h) for h in headers],
                "errors": row.errors,
            }
            for row in preview.rows
        ]
        context = {
            **self.admin_site.each_context(request),
            "opts": self.model._meta,
            "original": inventory,
            "title": f"Preview of {preview.filename} ({preview.kind})",
            "preview": preview,
            "headers": headers,
            "rows": rows,
        }
        return TemplateResponse(request, "admin/risk/inventory/preview.html", context)

    @admin.action(description="Fit magnitude-frequency from the selected inventories")
    def fit_magnitude_frequency(self, request, queryset):
        inventories = list(queryset.select_related("site"))
        sites = {i.site for i in inventories}
        if len(sites) != 1:
            self.message_user(request, "Select inventories of one site.", messages.ERROR)
            return None
        try:
            fit = inventory_services.mf_fit_create(
                site=sites.pop(), inventories=inventories, user=request.user
            )
        except ValidationError as exc:
            self.message_user(request, " ".join(exc.messages), messages.ERROR)
            return None
        self.message_user(request, f"{fit} stored; review it and accept it.", messages.SUCCESS)
        return HttpResponseRedirect(
            reverse("admin:risk_magnitudefrequencyfit_change", args=[fit.pk])
        )


class DepositFragmentInline(admin.TabularInline):
    model = DepositFragment
    fields = ["geom", "volume_m3", "measured_area_m2", "volume_law"]
    readonly_fields = fields
    extra = 0

    def has_add_permission(self, request, obj=None):
        return False


@admin.register(InventoryEvent)
class InventoryEventAdmin(GeometryTextAdmin):
    list_display = ["label", "inventory", "date_start", "date_end", "volume_m3", "source"]
    list_filter = ["inventory__site", "inventory"]
    search_fields = ["label"]
    inlines = [DepositFragmentInline]


@admin.register(FenceInterception)
class FenceInterceptionAdmin(admin.ModelAdmin):
    list_display = ["fence", "site", "observation_start", "observation_end", "blocks"]
    list_filter = ["site"]


def _fit_svg(fit: MagnitudeFrequencyFit, active: list[dict]) -> str:
    points = None
    if fit.volumes:
        points = mf_fit.empirical_exceedance(
            [v for v, _y in fit.volumes], [y for _v, y in fit.volumes]
        )
    return mf_fit.exceedance_svg(
        points=points,
        law=(fit.a, fit.b, fit.v_min_m3),
        table=[(r["lower_m3"], r["upper_m3"], r["annual_frequency"]) for r in active],
        table_label="active table",
    )


@admin.register(MagnitudeFrequencyFit)
class MagnitudeFrequencyFitAdmin(ReadOnlyAdmin):
    list_display = [
        "id",
        "site",
        "a",
        "b",
        "b_standard_error",
        "v_min_m3",
        "n_events",
        "created",
        "accepted_table",
    ]
    list_filter = ["site"]
    readonly_fields = [
        "site",
        "inventories_text",
        "a",
        "b",
        "b_standard_error",
        "v_min_m3",
        "n_events",
        "n_events_total",
        "observation_years",
        "ls_a",
        "ls_b",
        "note",
        "created",
        "created_by",
        "accepted_table",
    ]
    fields = readonly_fields
    actions = ["accept_as_new_version"]
    change_form_template = "admin/risk/magnitudefrequencyfit/change_form.html"

    @admin.display(description="inventories")
    def inventories_text(self, obj):
        return ", ".join(str(i) for i in obj.inventories.all())

    def get_urls(self):
        return [
            url_path(
                "<path:object_id>/accept/",
                self.admin_site.admin_view(self.accept_view),
                name="risk_magnitudefrequencyfit_accept",
            ),
            *super().get_urls(),
        ]

    def _can_accept(self, request) -> bool:
        return request.user.has_perm("risk.add_magnitudefrequencytable")

    def change_view(self, request, object_id, form_url="", extra_context=None):
        fit = self.get_object(request, object_id)
        extra_context = dict(extra_context or {})
        if fit is not None:
            active = inventory_services.active_table_frequencies(fit.site)
            active_by_label = {r["label"]: r["annual_frequency"] for r in active}
            extra_context.update(
                plot=mark_safe(_fit_svg(fit, active)),  # numbers and escaped labels only
                comparison=[
                    {
                        "label": r["label"],
                        "range": validators.volume_range_text(r["lower_m3"], r["upper_m3"]),
                        "fitted": r["annual_frequency"],
                        "active": active_by_label.get(r["label"]),
                    }
                    for r in fit.class_frequencies
                ],
                active_table=fit.site.mf_tables.filter(is_active=True).first(),
                can_accept=fit.accepted_table_id is None and self._can_accept(request),
            )
        return super().change_view(request, object_id, form_url, extra_context)

    def _accept(self, request, fit) -> bool:
        try:
            table = inventory_services.mf_fit_accept(fit=fit, user=request.user)
        except ValidationError as exc:
            self.message_user(request, f"{fit}: {' '.join(exc.messages)}", messages.ERROR)
            return False
        self.message_user(
            request, f"{table} created and activated; the site is marked stale.", messages.SUCCESS
        )
        return True

    def accept_view(self, request, object_id):
        fit = self.get_object(request, object_id)
        if fit is None:
            raise Http404("No such fit.")
        if request.method != "POST" or not self._can_accept(request):
            raise Http404("Accept with the button of the fit's page.")
        self._accept(request, fit)
        return HttpResponseRedirect(
            reverse("admin:risk_magnitudefrequencyfit_change", args=[fit.pk])
        )

    @admin.action(description="Accept as new version (creates and activates an MF table)")
    def accept_as_new_version(self, request, queryset):
        if not self._can_accept(request):
            self.message_user(request, "You may not create tables.", messages.ERROR)
            return
        if queryset.values("site").distinct().count() != queryset.count():
            self.message_user(request, "Select at most one fit per site.", messages.ERROR)
            return
        for fit in queryset:
            self._accept(request, fit)


# --------------------------------------------------------------------------------------------
# Calibration runs (issue 6): results, the sensitivity plot (inline SVG), apply to the site
# --------------------------------------------------------------------------------------------
from django.utils.safestring import mark_safe as _mark_safe  # noqa: E402

from . import calibration as calibration_services  # noqa: E402
from .models import CalibrationEvaluation, CalibrationRun  # noqa: E402


class CalibrationEvaluationInline(admin.TabularInline):
    model = CalibrationEvaluation
    fields = (
        "index",
        "stage",
        "batch",
        "status",
        "parameters_text",
        "epsilons_text",
        "objective",
        "worker",
        "elapsed_s",
    )
    readonly_fields = fields
    extra = 0
    can_delete = False
    ordering = ("index",)

    def has_add_permission(self, request, obj=None):
        return False

    def has_change_permission(self, request, obj=None):
        return False

    @admin.display(description="parameters")
    def parameters_text(self, obj):
        return ", ".join(f"{k}={v:.5g}" for k, v in sorted((obj.parameters or {}).items()))

    @admin.display(description="epsilons")
    def epsilons_text(self, obj):
        e = obj.epsilons or {}
        keys = ("rbsd", "runout", "cumulative_volume", "cog_m", "fragments_rel")
        return ", ".join(f"{k}={e[k]:.4g}" for k in keys if k in e) or obj.error


@admin.register(CalibrationRun)
class CalibrationRunAdmin(admin.ModelAdmin):
    """Read-only results of a calibration; the action copies the best set to the run's site."""

    list_display = (
        "name",
        "site",
        "status",
        "n_evaluations",
        "best_objective",
        "wall_time_s",
        "created",
    )
    list_filter = ("status",)
    actions = ["apply_to_site"]
    inlines = [CalibrationEvaluationInline]
    fields = (
        "name",
        "site",
        "status",
        "error",
        "results",
        "sensitivity_plot",
        "parameter_ranges",
        "repetitions",
        "simulation_seed",
        "search",
        "seed",
        "n_evaluations",
        "wall_time_s",
        "created",
        "started",
        "finished",
    )
    readonly_fields = fields

    def has_add_permission(self, request, obj=None):
        return False  # runs are started by calibration_start (they need a target)

    @admin.display(description="best set")
    def results(self, obj):
        if not obj.best_parameters:
            return "-"
        from simulator.calibration import ParameterSpace

        ranges = obj.parameter_ranges or {}
        best = obj.best_parameters
        space = ParameterSpace(ranges, (obj.search or {}).get("references"))
        searched = space.coordinates_of(best)
        edges = space.at_edges(best)
        rows = "".join(
            format_html(
                "<tr><td>{}</td><td>{}</td><td>[{}, {}]</td><td>{}</td></tr>",
                k,
                f"{v:.6g}",
                *(f"{b:.4g}" for b in ranges[k]),
                f"at the {edges[k]} end: widen the range" if k in edges else "",
            )
            for k, v in sorted(searched.items())
        ) + "".join(  # simulator parameters set through a law coordinate
            format_html("<tr><td>{}</td><td>{}</td><td>derived</td><td></td></tr>", k, f"{v:.6g}")
            for k, v in sorted(best.items())
            if k not in searched
        )
        eps = obj.best_epsilons or {}
        erows = "".join(
            format_html("<tr><td>{}</td><td>{}</td></tr>", k, f"{eps[k]:.5g}")
            for k in (
                "rbsd",
                "runout",
                "cumulative_volume",
                "cog_m",
                "fragments_rel",
                "objective",
                "fragments",
            )
            if k in eps
        )
        return format_html(
            "<table><tr><th>parameter</th><th>best</th><th>range</th><th></th></tr>{}</table>"
            "<table><tr><th>criterion</th><th>value</th></tr>{}</table>",
            _mark_safe(rows),
            _mark_safe(erows),
        )

    @admin.display(description="sensitivity (one at a time, around the best set)")
    def sensitivity_plot(self, obj):
        if not obj.sensitivity:
            return "-"
        from simulator.calibration import sensitivity_svg

        # built from numbers and html-escaped parameter names only
        return _mark_safe(sensitivity_svg(obj.sensitivity))  # noqa: S308

    @admin.action(description="Apply the best set to the run's site")
    def apply_to_site(self, request, queryset):
        if not request.user.has_perm("risk.change_site"):
            self.message_user(request, "You may not change sites.", messages.ERROR)
            return
        for run in queryset.select_related("site"):
            try:
                site = calibration_services.calibration_apply(run=run)
            except ValidationError as exc:
                self.message_user(request, f"{run.name}: {' '.join(exc.messages)}", messages.ERROR)
                continue
            self.message_user(
                request,
                f"{run.name}: best set applied to {site}; the site is marked stale.",
                messages.SUCCESS,
            )


from .models import RiskSnapshot  # noqa: E402


@admin.register(RiskSnapshot)
class RiskSnapshotAdmin(admin.ModelAdmin):
    """The risk history: each section's QRA with the input versions it came from (read-only)."""

    list_display = (
        "section",
        "fragmentation",
        "fences",
        "total_risk",
        "mf_table_version",
        "vulnerability_version",
        "analysis",
        "created",
    )
    list_filter = ("site", "fragmentation", "fences")
    ordering = ("-created",)

    def has_add_permission(self, request):
        return False

    def has_change_permission(self, request, obj=None):
        return False
