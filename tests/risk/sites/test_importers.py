"""Import of sections, fences and sources through OGR: GeoJSON, GeoPackage, Shapefile.

Each kind of bad input rejects the whole file, names the feature, and writes nothing.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest
from django.core.exceptions import ValidationError

from risk.models import Fence, SourceArea, TrailSection
from risk.sites import importers
from tests.risk import factories as f

pytestmark = pytest.mark.django_db


def _feature(geom, **properties) -> dict:
    return {"type": "Feature", "properties": properties, "geometry": json.loads(geom.geojson)}


def write_geojson(path: Path, features: list[dict], srid: int | None = None) -> Path:
    """A GeoJSON FeatureCollection; with ``srid`` it carries a (legacy) named crs member."""
    collection = {"type": "FeatureCollection", "features": features}
    if srid is not None:
        collection["crs"] = {"type": "name", "properties": {"name": f"EPSG:{srid}"}}
    path.write_text(json.dumps(collection))
    return path


def ogr2ogr(source: Path, target: Path, driver: str, *extra: str) -> Path:
    subprocess.run(
        ["ogr2ogr", "-f", driver, str(target), str(source), *extra], check=True, capture_output=True
    )
    return target


def wgs84(geom):
    return geom.transform(4326, clone=True)


def test_geojson_sections_in_wgs84_are_reprojected_to_the_site_crs(site, tmp_path):
    path = write_geojson(
        tmp_path / "trail.geojson",
        [
            _feature(wgs84(f.line((10, 20), (60, 25))), name="upper", visitors=800, V_P=3.5),
            _feature(wgs84(f.line((60, 25), (110, 20))), NAME="lower", visitors_per_day=400),
        ],
    )
    sections = importers.trail_sections_import(site=site, path=path)
    assert [s.name for s in sections] == ["upper", "lower"]
    upper = TrailSection.objects.get(site=site, name="upper")
    assert upper.geom.srid == 2056
    assert upper.geom.coords[0] == pytest.approx((f.X0 + 10, f.Y0 - 100 + 20), abs=0.01)
    assert upper.visitors_per_day == 800 and upper.walking_speed_kmh == 3.5
    lower = TrailSection.objects.get(site=site, name="lower")
    assert lower.person_width_m == 0.5 and lower.walking_speed_kmh == 4.0  # defaults
    site.refresh_from_db()
    assert site.stale


def test_geopackage_fences_are_imported(site, tmp_path):
    geojson = write_geojson(
        tmp_path / "fences.geojson",
        [
            _feature(f.line((20, 50), (60, 52)), name="F1", height_m=3, capacity_kj=1000),
            _feature(f.line((60, 52), (100, 50)), name="F2", height=4.5, capacity=2000),
        ],
        srid=2056,
    )
    gpkg = ogr2ogr(geojson, tmp_path / "fences.gpkg", "GPKG")
    fences = importers.fences_import(site=site, path=gpkg)
    assert {(x.name, x.height_m, x.capacity_kj) for x in fences} == {
        ("F1", 3.0, 1000.0),
        ("F2", 4.5, 2000.0),
    }
    assert Fence.objects.filter(site=site).count() == 2


def test_shapefile_sources_with_prj_are_imported_in_another_crs(site, tmp_path):
    in_utm = f.box(40, 80, 80, 95).transform(32632, clone=True)
    geojson = write_geojson(
        tmp_path / "src.geojson", [_feature(in_utm, name="cliff", weight=2)], srid=32632
    )
    shp = ogr2ogr(geojson, tmp_path / "src.shp", "ESRI Shapefile")
    assert shp.with_suffix(".prj").exists()
    (source,) = importers.sources_import(site=site, path=shp)
    source.refresh_from_db()
    assert source.geom.srid == 2056 and source.weight == 2.0
    assert source.geom.area == pytest.approx(40 * 15, rel=1e-3)


def test_shapefile_without_prj_is_rejected(site, tmp_path):
    geojson = write_geojson(
        tmp_path / "src.geojson", [_feature(f.box(40, 80, 80, 95), name="c")], srid=2056
    )
    shp = ogr2ogr(geojson, tmp_path / "src.shp", "ESRI Shapefile")
    shp.with_suffix(".prj").unlink()
    with pytest.raises(ValidationError, match="no CRS"):
        importers.sources_import(site=site, path=shp)
    assert not SourceArea.objects.exists()


def _assert_rejected(site, path, kind, *fragments, defaults=None):
    with pytest.raises(ValidationError) as caught:
        importers.features_import(site=site, path=path, kind=kind, defaults=defaults)
    text = "\n".join(caught.value.messages)
    for fragment in fragments:
        assert fragment in text, text
    model = importers.KINDS[kind].model
    assert not model.objects.filter(site=site).exists(), "nothing may be written"
    return text


def test_an_invalid_geometry_rejects_the_whole_file_naming_the_feature(site, tmp_path):
    from django.contrib.gis.geos import Polygon

    base_x, base_y = f.X0, f.Y0 - 100
    bowtie = Polygon(
        (
            (base_x + 40, base_y + 80),
            (base_x + 80, base_y + 95),
            (base_x + 80, base_y + 80),
            (base_x + 40, base_y + 95),
            (base_x + 40, base_y + 80),
        ),
        srid=2056,
    )
    path = write_geojson(
        tmp_path / "src.geojson",
        [
            _feature(f.box(40, 80, 60, 95), name="good"),
            _feature(bowtie, name="bowtie"),
        ],
        srid=2056,
    )
    _assert_rejected(site, path, "sources", "feature 2 ('bowtie')", "Self-intersection")


def test_an_out_of_extent_feature_in_a_geopackage_rejects_the_file(site, tmp_path):
    geojson = write_geojson(
        tmp_path / "t.geojson",
        [
            _feature(f.line((10, 20), (60, 25)), name="inside", visitors_per_day=10),
            _feature(f.line((60, 25), (500, 20)), name="runaway", visitors_per_day=10),
        ],
        srid=2056,
    )
    gpkg = ogr2ogr(geojson, tmp_path / "t.gpkg", "GPKG")
    _assert_rejected(site, gpkg, "sections", "feature 2 ('runaway')", "not inside the DEM extent")


def test_a_point_where_a_line_is_expected_is_rejected(site, tmp_path):
    path = write_geojson(
        tmp_path / "t.geojson",
        [
            _feature(f.point(10, 10), name="dot", visitors_per_day=10),
        ],
        srid=2056,
    )
    _assert_rejected(site, path, "sections", "feature 1 ('dot')", "expected LineString")


def test_a_missing_attribute_is_rejected_unless_a_default_is_given(site, tmp_path):
    path = write_geojson(
        tmp_path / "fences.geojson",
        [
            _feature(f.line((20, 50), (100, 50)), name="F1", height_m=3),
        ],
        srid=2056,
    )
    _assert_rejected(site, path, "fences", "feature 1 ('F1')", "no capacity_kj (kJ)")
    (fence,) = importers.fences_import(site=site, path=path, defaults={"capacity_kj": 500})
    assert fence.capacity_kj == 500


def test_non_positive_or_non_numeric_attributes_are_rejected_with_their_unit(site, tmp_path):
    path = write_geojson(
        tmp_path / "t.geojson",
        [
            _feature(
                f.line((10, 20), (60, 25)), name="a", visitors_per_day=10, walking_speed_kmh=0
            ),
            _feature(f.line((60, 25), (100, 20)), name="b", visitors_per_day="many"),
        ],
        srid=2056,
    )
    text = _assert_rejected(
        site, path, "sections", "feature 1 ('a')", "km/h", "feature 2 ('b')", "persons/day"
    )
    assert "walking_speed_kmh must be > 0 km/h" in text


def test_duplicate_names_and_unnamed_features(site, tmp_path):
    path = write_geojson(
        tmp_path / "t.geojson",
        [
            _feature(f.line((10, 20), (60, 25)), name="same", visitors_per_day=10),
            _feature(f.line((60, 25), (100, 20)), name="same", visitors_per_day=10),
        ],
        srid=2056,
    )
    _assert_rejected(site, path, "sections", "feature 2 ('same')", "already used by feature 1")
    unnamed = write_geojson(
        tmp_path / "u.geojson",
        [
            _feature(f.line((10, 20), (60, 25)), visitors_per_day=10),
        ],
        srid=2056,
    )
    (section,) = importers.trail_sections_import(site=site, path=unnamed)
    assert section.name == "section 1"
    _assert_rejected_again = pytest.raises(ValidationError, match="already has a section")
    with _assert_rejected_again:
        importers.trail_sections_import(site=site, path=unnamed)


def test_a_line_with_z_and_a_one_part_multiline_are_accepted(site, tmp_path):
    from django.contrib.gis.geos import LineString, MultiLineString

    base_x, base_y = f.X0, f.Y0 - 100
    with_z = LineString((base_x + 10, base_y + 20, 700), (base_x + 50, base_y + 20, 705), srid=2056)
    multi = MultiLineString(f.line((50, 20), (90, 20)), srid=2056)
    path = write_geojson(
        tmp_path / "t.geojson",
        [
            _feature(with_z, name="z", visitors_per_day=10),
            _feature(multi, name="multi", visitors_per_day=10),
        ],
        srid=2056,
    )
    sections = importers.trail_sections_import(site=site, path=path)
    assert [s.geom.hasz for s in sections] == [False, False]
    assert sections[1].geom.geom_type == "LineString"


def test_unsupported_unreadable_empty_and_oversized_files(site, tmp_path, settings):
    csv = tmp_path / "t.csv"
    csv.write_text("a,b\n")
    with pytest.raises(ValidationError, match="unsupported file type"):
        importers.trail_sections_import(site=site, path=csv)
    broken = tmp_path / "broken.geojson"
    broken.write_text("{not json")
    with pytest.raises(ValidationError, match="not a readable"):
        importers.trail_sections_import(site=site, path=broken)
    with pytest.raises(ValidationError, match="no such file"):
        importers.trail_sections_import(site=site, path=tmp_path / "missing.gpkg")
    empty = write_geojson(tmp_path / "empty.geojson", [], srid=2056)
    with pytest.raises(ValidationError, match="no features"):
        importers.trail_sections_import(site=site, path=empty)
    settings.ROCKRISK_MAX_VECTOR_BYTES = 10
    with pytest.raises(ValidationError, match="ROCKRISK_MAX_VECTOR_BYTES"):
        importers.trail_sections_import(site=site, path=empty)


def test_a_geopackage_with_several_layers_needs_a_layer_name(site, tmp_path):
    sections = write_geojson(
        tmp_path / "sections.geojson",
        [_feature(f.line((10, 20), (60, 25)), name="s", visitors_per_day=10)],
        srid=2056,
    )
    fences = write_geojson(
        tmp_path / "fences.geojson",
        [_feature(f.line((20, 50), (100, 50)), name="f", height_m=3, capacity_kj=100)],
        srid=2056,
    )
    gpkg = tmp_path / "all.gpkg"
    ogr2ogr(sections, gpkg, "GPKG", "-nln", "sections")
    ogr2ogr(fences, gpkg, "GPKG", "-update", "-nln", "fences")
    with pytest.raises(ValidationError, match="has 2 layers"):
        importers.fences_import(site=site, path=gpkg)
    (fence,) = importers.fences_import(site=site, path=gpkg, layer="fences")
    assert fence.name == "f"


# --- manage.py site_import ---------------------------------------------------------------------


def _inputs(tmp_path):
    sections = write_geojson(
        tmp_path / "trail.geojson",
        [_feature(wgs84(f.line((10, 20), (110, 22))), name="trail", visitors=1400)],
    )
    fences_json = write_geojson(
        tmp_path / "fences.geojson",
        [_feature(f.line((20, 50), (100, 50)), name="F1", height_m=3)],
        srid=2056,
    )
    fences = ogr2ogr(fences_json, tmp_path / "fences.gpkg", "GPKG")
    sources_json = write_geojson(
        tmp_path / "src.geojson", [_feature(f.box(40, 80, 80, 95), name="cliff")], srid=2056
    )
    sources = ogr2ogr(sources_json, tmp_path / "src.shp", "ESRI Shapefile")
    return sections, fences, sources


def test_site_import_loads_a_geotiff_and_its_features(dem_path, tmp_path):
    from io import StringIO

    from django.core.management import call_command

    from risk.models import Site

    sections, fences, sources = _inputs(tmp_path)
    out = StringIO()
    call_command(
        "site_import",
        "--name",
        "Real site",
        "--dem",
        str(dem_path),
        "--sections",
        str(sections),
        "--fences",
        str(fences),
        "--sources",
        str(sources),
        "--fence-capacity",
        "1000",
        stdout=out,
    )
    site = Site.objects.get(name="Real site")
    assert site.srid == 2056 and site.trail_sections.count() == 1
    assert site.fences.get().capacity_kj == 1000 and site.source_areas.count() == 1
    assert "EPSG:2056" in out.getvalue() and "1 sections, 1 fences, 1 sources" in out.getvalue()


def test_site_import_writes_nothing_when_a_file_is_bad(dem_path, tmp_path, media_root):
    from django.core.management import CommandError, call_command

    from risk.models import Site

    sections, fences, sources = _inputs(tmp_path)
    # the fences lack capacity_kj and no --fence-capacity is given: the whole import fails
    with pytest.raises(CommandError, match=r"Nothing was imported:[\s\S]*feature 1 \('F1'\)"):
        call_command(
            "site_import",
            "--name",
            "Real site",
            "--dem",
            str(dem_path),
            "--sections",
            str(sections),
            "--fences",
            str(fences),
        )
    assert not Site.objects.exists() and not TrailSection.objects.exists()
    assert not [p for p in media_root.rglob("*") if p.is_file()]
    bad_dem = f.write_geotiff(tmp_path / "nodata.tif", nodata=None)
    with pytest.raises(CommandError, match="no nodata value"):
        call_command("site_import", "--name", "x", "--dem", str(bad_dem))
    with pytest.raises(CommandError, match="not a readable JSON"):
        call_command(
            "site_import",
            "--name",
            "x",
            "--dem",
            str(dem_path),
            "--parameters",
            str(tmp_path / "missing.json"),
        )
