"""Load a real DEM GeoTIFF (and optional land cover, trail sections, fences, sources) as a site.

    python manage.py site_import --name "Monasterio de Piedra" --dem dem.tif \\
        [--landcover lc.tif [--materials mapping.yaml]] [--sections trail.geojson] \\
        [--fences fences.gpkg] \\
        [--sources cliffs.shp] [--parameters params.json] [--visitors-per-day 1400] \\
        [--fence-height 3] [--fence-capacity 1000] [--slug SLUG] [--description TEXT]

The DEM must be a one-band GeoTIFF in a projected CRS in metres (EPSG code), north-up with
square cells and a nodata value. Vector files (GeoJSON, GeoPackage, Shapefile) in any CRS are
reprojected to the DEM's. ``--materials`` is a land-cover mapping file (YAML or JSON, the format
of ``simulator/landcover/authume.yaml``, docs/materials.md): land-cover class -> library preset,
optionally with overrides, and the default material; every class it lists must be present in
the land-cover raster. All or nothing: on any error the command stops with a message naming
the file and feature, and no site, feature or stored file is left behind.
"""

from __future__ import annotations

import json
from pathlib import Path

from django.core.exceptions import ValidationError
from django.core.management.base import BaseCommand, CommandError
from django.db import transaction

from risk.sites import importers
from risk.sites import services as site_services
from risk.sites.selectors import site_landcover_classes


class Command(BaseCommand):
    help = (
        "Create a site from a DEM GeoTIFF and import its trail sections, fences and source areas "
        "(GeoJSON, GeoPackage or Shapefile, any CRS); nothing is written if anything is invalid."
    )

    def add_arguments(self, parser):
        parser.add_argument("--name", required=True, help="name of the new site")
        parser.add_argument("--dem", required=True, type=Path, help="DEM GeoTIFF (elevations, m)")
        parser.add_argument("--landcover", type=Path, help="land-cover GeoTIFF on the DEM grid")
        parser.add_argument(
            "--materials",
            type=Path,
            help="land-cover mapping file (YAML/JSON): class -> library material "
            "(docs/materials.md)",
        )
        parser.add_argument("--sections", type=Path, help="trail sections (LineStrings)")
        parser.add_argument("--fences", type=Path, help="rockfall fences (LineStrings)")
        parser.add_argument("--sources", type=Path, help="source areas (Polygons or Points)")
        parser.add_argument("--layer-sections", help="layer name in a multi-layer file")
        parser.add_argument("--layer-fences", help="layer name in a multi-layer file")
        parser.add_argument("--layer-sources", help="layer name in a multi-layer file")
        parser.add_argument(
            "--parameters", type=Path, help="JSON file of the site's simulation parameters"
        )
        parser.add_argument(
            "--visitors-per-day",
            type=float,
            help="default f_p for sections without the attribute (persons/day)",
        )
        parser.add_argument(
            "--person-width",
            type=float,
            help="default l_p (m) for sections without it (else 0.5 m)",
        )
        parser.add_argument(
            "--walking-speed",
            type=float,
            help="default v_p (km/h) for sections without it (else 4 km/h)",
        )
        parser.add_argument(
            "--fence-height", type=float, help="default height (m) for fences without the attribute"
        )
        parser.add_argument(
            "--fence-capacity",
            type=float,
            help="default energy capacity (kJ) for fences without the attribute",
        )
        parser.add_argument("--slug", help="URL name (default: from the name)")
        parser.add_argument("--description", default="")
        parser.add_argument(
            "--synthetic", action="store_true", help="label the site as synthetic terrain"
        )

    def handle(self, *args, **options):
        parameters = self._parameters(options["parameters"])
        mapping = self._mapping(options["materials"], options["landcover"], parameters)
        defaults = {
            "sections": {
                "visitors_per_day": options["visitors_per_day"],
                "person_width_m": options["person_width"],
                "walking_speed_kmh": options["walking_speed"],
            },
            "fences": {
                "height_m": options["fence_height"],
                "capacity_kj": options["fence_capacity"],
            },
            "sources": {},
        }
        site = None
        try:
            with transaction.atomic():
                site = site_services.site_create(
                    name=options["name"],
                    dem_path=options["dem"],
                    landcover_path=options["landcover"],
                    parameters=parameters,
                    slug=options["slug"],
                    description=options["description"],
                    is_synthetic=options["synthetic"],
                )
                if mapping is not None:
                    self._materials_set(site, options["materials"], mapping)
                counts = {}
                for kind in ("sections", "fences", "sources"):
                    path = options[kind]
                    if path is None:
                        continue
                    kind_defaults = {k: v for k, v in defaults[kind].items() if v is not None}
                    saved = importers.features_import(
                        site=site,
                        path=path,
                        kind=kind,
                        defaults=kind_defaults,
                        layer=options[f"layer_{kind}"],
                    )
                    counts[kind] = len(saved)
        except ValidationError as exc:
            if site is not None:
                site_services.site_files_delete(site=site)
            raise CommandError("Nothing was imported:\n  " + "\n  ".join(exc.messages)) from exc
        except BaseException:
            if site is not None:
                site_services.site_files_delete(site=site)
            raise
        summary = ", ".join(f"{n} {kind}" for kind, n in counts.items()) or "no features"
        self.stdout.write(
            self.style.SUCCESS(
                f"Site {site.name!r} (slug {site.slug}, id {site.pk}) created: EPSG:{site.srid}, "
                f"{site.width} x {site.height} cells of {site.cell_size:g} m; {summary}."
            )
        )
        weights = sorted({float(w) for w in site.source_areas.values_list("weight", flat=True)})
        if weights:
            # the weight is each area's share of the releases per cell (ADR 0013)
            self.stdout.write(
                f"Source weights (release susceptibility, per cell): "
                f"{', '.join(f'{w:g}' for w in weights[:10])}"
                + (" (all 1: every cell alike)" if weights == [1.0] else "")
            )
        if site.volume_classes.count() == 0:
            self.stdout.write(
                "Next: add volume classes, a magnitude-frequency table and vulnerabilities in the "
                "admin, then 'Analyse site'."
            )

    def _mapping(self, path: Path | None, landcover: Path | None, parameters: dict):
        """The mapping file parsed and checked (presets, fields) before anything is written."""
        if path is None:
            return None
        from simulator import materials
        from simulator.errors import ParameterError

        if landcover is None:
            raise CommandError(f"--materials {path}: maps land-cover classes; give --landcover.")
        if "materials" in parameters or "default_material" in parameters:
            raise CommandError(
                f"--materials {path}: the --parameters file has 'materials' or "
                f"'default_material' too; give the materials in one place."
            )
        try:
            materials.load_mapping(path)
            mapping = materials.read_mapping_file(path)
        except ParameterError as exc:
            raise CommandError(f"Nothing was imported: {exc}") from exc
        if mapping.get("slope_split"):
            raise CommandError(
                f"--materials {path}: 'slope_split' is not supported by the site import yet "
                f"(a site stores its classes' materials, not a split of its raster); split the "
                f"land-cover raster before importing it, or run the simulator with the mapping."
            )
        return mapping

    def _materials_set(self, site, path: Path, mapping: dict) -> None:
        """The mapping's classes against the stored raster's, then into the parameters."""
        from simulator import materials
        from simulator.errors import ParameterError

        try:
            materials.load_mapping(path, known_classes=site_landcover_classes(site))
        except ParameterError as exc:
            raise ValidationError(str(exc)) from exc
        site_services.site_materials_set(
            site=site,
            materials=mapping.get("classes"),
            default_material=mapping.get("default"),
            where=str(path),
        )

    def _parameters(self, path: Path | None) -> dict:
        if path is None:
            return {}
        try:
            data = json.loads(Path(path).read_text())
        except (OSError, ValueError) as exc:
            raise CommandError(f"--parameters {path}: not a readable JSON file: {exc}") from exc
        if not isinstance(data, dict):
            raise CommandError(f"--parameters {path}: a JSON object is required.")
        return data
