"""The exports read back with the libraries a GIS and a spreadsheet use: CSV,
XLSX (openpyxl), GeoPackage and GeoJSON (pyogrio), GeoTIFF (rasterio), against the API's
numbers; and the safe file names."""

from __future__ import annotations

import io

import numpy as np
import pytest

from tests.frontend.conftest import CLASSES, RASTER_KINDS, SRID, build_analysed_site
from tests.risk.helpers import csv_metadata, csv_rows

pytestmark = pytest.mark.django_db


@pytest.fixture
def analysed(media_root, tmp_path):
    return build_analysed_site(tmp_path)


@pytest.fixture
def client(engineer_client):
    return engineer_client


def _download(client, url: str, media_type: str):
    response = client.get(url)
    assert response.status_code == 200, (url, response.content[:300])
    assert response["Content-Type"].startswith(media_type), response["Content-Type"]
    disposition = response["Content-Disposition"]
    assert disposition.startswith('attachment; filename="testhang-'), disposition
    return response.content, disposition.split('filename="', 1)[1].rstrip('"')


def _qra(client, site, fragmentation, fences):
    return client.get(
        f"/api/sites/{site.pk}/qra/?fragmentation={int(fragmentation)}&fences={int(fences)}"
    ).json()


def test_qra_table_csv_has_every_section_configuration_and_class(client, analysed):
    site = analysed.site
    content, name = _download(client, f"/api/sites/{site.pk}/qra-table.csv", "text/csv")
    assert name == "testhang-qra-table.csv"
    rows = csv_rows(content)
    n_sections = len(analysed.sections)
    assert len(rows) == 4 * (n_sections * len(CLASSES) + n_sections + 1)
    assert {"n_i_events_per_yr", "v", "p_x_d", "p_t_x", "risk_per_yr"} <= set(rows[0])
    for fragmentation in (False, True):
        for fences in (False, True):
            qra = _qra(client, site, fragmentation, fences)
            mine = [
                r
                for r in rows
                if r["fragmentation"] == str(int(fragmentation)) and r["fences"] == str(int(fences))
            ]
            site_total = next(r for r in mine if r["row"] == "site total")
            assert float(site_total["risk_per_yr"]) == pytest.approx(qra["total_risk"], rel=1e-12)
            assert float(site_total["ci95_low_per_yr"]) == pytest.approx(qra["ci_low"])
            for section in qra["sections"]:
                total = next(
                    r
                    for r in mine
                    if r["row"] == "section total" and r["section_id"] == str(section["section_id"])
                )
                assert float(total["risk_per_yr"]) == pytest.approx(
                    section["total_risk"], rel=1e-12
                )
                assert float(total["individual_risk_per_yr"]) == pytest.approx(
                    section["individual_risk"], rel=1e-12
                )
                assert total["against_lines"] == section["acceptability"]["zone"]
                for item in section["classes"]:
                    row = next(
                        r
                        for r in mine
                        if r["row"] == "class"
                        and r["section_id"] == str(section["section_id"])
                        and r["volume_class"] == item["label"]
                    )
                    assert float(row["p_x_d"]) == pytest.approx(item["reach_probability"])
                    assert float(row["p_t_x"]) == pytest.approx(item["exposure"])
                    assert float(row["risk_per_yr"]) == pytest.approx(item["risk"], rel=1e-12)
                    assert float(row["n_i_events_per_yr"]) == item["annual_frequency"]


def test_qra_table_of_one_section_and_the_xlsx(client, analysed):
    from openpyxl import load_workbook

    site, section = analysed.site, analysed.sections[0]
    content, _ = _download(
        client, f"/api/sites/{site.pk}/qra-table.csv?section={section.pk}", "text/csv"
    )
    rows = csv_rows(content)
    assert {r["section_id"] for r in rows} == {str(section.pk)}
    assert len(rows) == 4 * (len(CLASSES) + 1)
    content, name = _download(
        client,
        f"/api/sites/{site.pk}/qra-table.xlsx",
        "application/vnd.openxmlformats-officedocument.spreadsheetml.sheet",
    )
    assert name.endswith(".xlsx")
    workbook = load_workbook(io.BytesIO(content))
    assert workbook.sheetnames == ["qra-table", "About"]
    sheet = workbook["qra-table"]
    header = [c.value for c in sheet[1]]
    assert header[:3] == ["row", "section_id", "section"] and "risk_per_yr" in header
    csv_all = csv_rows(client.get(f"/api/sites/{site.pk}/qra-table.csv").content)
    assert sheet.max_row - 1 == len(csv_all)
    risk = header.index("risk_per_yr")
    assert [r[risk].value for r in sheet.iter_rows(min_row=2)] == pytest.approx(
        [float(r["risk_per_yr"]) for r in csv_all]
    )
    about = {r[0].value: r[1].value for r in workbook["About"].iter_rows() if r[0].value}
    assert about["CRS of the site"] == f"EPSG:{SRID}"
    assert about["analysis"] == str(analysed.analysis.pk)
    assert "Annual probability of loss of life, all visitors (see risk unit)" in {
        r[2].value for r in workbook["About"].iter_rows()
    }
    assert about["exposure cap (exposure_cap)"].startswith("poisson: P(at least one death")


@pytest.mark.parametrize(("fmt", "epsg"), [("gpkg", SRID), ("geojson", 4326)])
def test_sections_with_their_risk_open_with_their_crs(client, analysed, tmp_path, fmt, epsg):
    import pyogrio
    from pyogrio.raw import read

    site = analysed.site
    media = "application/geopackage+sqlite3" if fmt == "gpkg" else "application/geo+json"
    content, name = _download(client, f"/api/sites/{site.pk}/section-risk.{fmt}", media)
    path = tmp_path / name
    path.write_bytes(content)
    info = pyogrio.read_info(path)
    assert info["crs"] == f"EPSG:{epsg}"
    assert info["features"] == len(analysed.sections)
    assert info["geometry_type"] == "LineString"
    meta, _fids, geometries, values = read(path)
    fields = dict(zip(meta["fields"], values, strict=True))
    by_id = dict(zip(fields["section_id"], range(len(geometries)), strict=True))
    for fragmentation, fences, key in (
        (False, False, "unfrag_natural"),
        (True, False, "frag_natural"),
        (False, True, "unfrag_fences"),
        (True, True, "frag_fences"),
    ):
        for section in _qra(client, site, fragmentation, fences)["sections"]:
            i = by_id[section["section_id"]]
            assert fields[f"risk_{key}_per_yr"][i] == pytest.approx(section["total_risk"])
            assert fields[f"ci95_high_{key}_per_yr"][i] == pytest.approx(section["ci_high"])
    lengths = {s.pk: s.geom.length for s in analysed.sections}
    for section_id, i in by_id.items():
        assert fields["length_m"][i] == pytest.approx(lengths[section_id])
    if fmt == "gpkg":
        assert "column_risk_frag_fences_per_yr" in info["layer_metadata"]
        first = analysed.sections[0]
        x0, y0 = first.geom.coords[0]
        from django.contrib.gis.geos import GEOSGeometry

        line = GEOSGeometry(memoryview(geometries[by_id[first.pk]]))
        assert line.coords[0] == pytest.approx((x0, y0))
    else:
        lon, lat = _first_lonlat(content)
        assert 7.0 < lon < 8.0 and 46.5 < lat < 47.5  # EPSG:2056 near Bern, lon/lat order


def _first_lonlat(content: bytes):
    import json

    feature = json.loads(content)["features"][0]
    return feature["geometry"]["coordinates"][0]


def test_deposit_points_geopackage(client, analysed, tmp_path):
    import pyogrio
    from pyogrio.raw import read

    from risk.models import Deposit

    site = analysed.site
    content, name = _download(
        client, f"/api/sites/{site.pk}/deposit-points.gpkg", "application/geopackage+sqlite3"
    )
    path = tmp_path / name
    path.write_bytes(content)
    info = pyogrio.read_info(path)
    assert info["crs"] == f"EPSG:{SRID}" and info["geometry_type"] == "Point"
    assert info["features"] == Deposit.objects.filter(scenario__analysis=analysed.analysis).count()
    meta, _fids, _geoms, values = read(path)
    fields = dict(zip(meta["fields"], values, strict=True))
    stored = {d.pk: d for d in Deposit.objects.all()}
    for deposit_id, volume, runout in zip(
        fields["deposit_id"][:50], fields["volume_m3"][:50], fields["runout_m"][:50], strict=True
    ):
        assert volume == pytest.approx(stored[deposit_id].volume_m3)
        assert runout == pytest.approx(stored[deposit_id].runout_m)
    assert set(fields["status_name"]) == {"stopped"}
    assert "column_volume_m3" in info["layer_metadata"]


def test_deposit_status_names_agree_with_the_simulator():
    from risk.exports.selectors import DEPOSIT_STATUS_NAMES
    from simulator import STATUS_NAMES

    assert DEPOSIT_STATUS_NAMES == STATUS_NAMES


def test_fn_curves_csv_against_the_section_api(client, analysed):
    site, section = analysed.site, analysed.sections[0]
    content, _ = _download(client, f"/api/sites/{site.pk}/fn-curves.csv", "text/csv")
    rows = csv_rows(content)
    assert {r["section_id"] for r in rows} == {str(s.pk) for s in analysed.sections}
    api = client.get(f"/api/sections/{section.pk}/qra/").json()
    for entry in api["configurations"]:
        config = entry["configuration"]
        mine = [
            r
            for r in rows
            if r["section_id"] == str(section.pk)
            and r["fragmentation"] == str(int(config["fragmentation"]))
            and r["fences"] == str(int(config["fences"]))
        ]
        assert [int(r["n_fatalities"]) for r in mine] == [
            p["fatalities"] for p in entry["fn_curve"]
        ]
        assert [float(r["f_events_per_yr"]) for r in mine] == pytest.approx(
            [p["annual_frequency"] for p in entry["fn_curve"]]
        )


def test_every_scenario_raster_is_a_geotiff_with_crs_nodata_and_unit(client, analysed):
    import rasterio
    from rasterio.io import MemoryFile

    from risk.exports.rasters import NODATA

    index = client.get(f"/api/sites/{analysed.site.pk}/exports/").json()
    # the P95 rasters are listed, the other percentiles on request
    assert len(index["rasters"]) == len(analysed.scenarios) * (len(RASTER_KINDS) - 1)
    assert {e["kind"] for e in index["rasters"]} >= {"energy_p95", "max_energy_kj"}
    assert "energy_p50" not in {e["kind"] for e in index["rasters"]}
    everything = client.get(f"/api/sites/{analysed.site.pk}/exports/?percentiles=all").json()
    assert len(everything["rasters"]) == len(analysed.scenarios) * len(RASTER_KINDS)
    labels = {e["kind"]: e["label"] for e in everything["rasters"]}
    assert labels["energy_p95"] == "P95 kinetic energy (kJ)"
    assert labels["max_energy_kj"] == "Kinetic energy, largest seen (kJ)"
    units = {
        "max_energy_kj": "kJ",
        "passages": "count",
        "reach_probability": "1",
        "energy_p95": "kJ",
        "energy_p50": "kJ",
        "max_height_m": "m",
        "deposit_count": "count",
        "deposit_volume": "m3",
    }
    for entry in everything["rasters"]:
        content, name = _download(client, entry["url"], "image/tiff")
        assert name.endswith(f"-{entry['kind'].replace('_', '-')}.tif") or name.endswith(".tif")
        from risk.models import ScenarioRaster

        stored = ScenarioRaster.objects.get(scenario_id=entry["scenario_id"], kind=entry["kind"])
        with MemoryFile(content) as memory, memory.open() as src:
            assert src.crs.to_epsg() == SRID
            assert src.nodata == NODATA
            assert src.units == (units[entry["kind"]],)
            assert src.tags(1)["UNIT"] == units[entry["kind"]]
            assert src.tags()["SCENARIO_ID"] == str(entry["scenario_id"])
            exported = src.read(1)
            with rasterio.open(stored.file.path) as original:
                values = original.read(1)
                assert src.transform == original.transform
            valid = exported != NODATA
            # the synthetic DEM has no nodata: only cells nothing entered (percentiles, NaN)
            np.testing.assert_array_equal(valid, np.isfinite(values))
            np.testing.assert_array_equal(exported[valid], values[valid])


def test_a_raster_over_dem_nodata_is_nodata(client, media_root, tmp_path):
    """Cells where the DEM has no elevation are nodata in the export."""
    import rasterio
    from rasterio.io import MemoryFile

    from risk.exports.rasters import NODATA, geotiff_bytes
    from tests.frontend.conftest import dem_array, write_geotiff

    dem = dem_array()
    dem[:10, :10] = -9999.0
    dem_path = write_geotiff(tmp_path / "dem.tif", dem)
    raster_path = write_geotiff(tmp_path / "r.tif", np.ones_like(dem), nodata=None)
    with open(raster_path, "rb") as source, open(dem_path, "rb") as grid:
        content = geotiff_bytes(source, unit="kJ", description="d", tags={"A": 1}, dem=grid)
    with MemoryFile(content) as memory, memory.open() as src:
        data = src.read(1)
    assert (data[:10, :10] == NODATA).all() and (data[10:, 10:] == 1).all()
    assert rasterio  # imported for MemoryFile's driver registration


def test_missing_raster_and_unknown_format_answer_in_json(client, analysed):
    from risk.models import ScenarioRaster

    scenario = analysed.scenarios[0]
    ScenarioRaster.objects.filter(scenario=scenario, kind="deposit_volume").delete()
    response = client.get(f"/api/scenarios/{scenario.pk}/rasters/deposit_volume.tif")
    assert response.status_code == 404
    assert response["Content-Type"].startswith("application/json")
    assert client.get(f"/api/sites/{analysed.site.pk}/qra-table.pdf").status_code == 404


def test_anonymous_downloads_get_401(analysed):
    from django.test import Client

    response = Client().get(f"/api/sites/{analysed.site.pk}/qra-table.csv")
    assert response.status_code == 401 and response["Content-Type"].startswith("application/json")


@pytest.mark.parametrize(
    ("slug", "expected"),
    [
        ("../../etc/passwd", "etcpasswd-qra-table.csv"),
        ('a"; filename=x.exe', "a-filenamexexe-qra-table.csv"),
        ("", "site-qra-table.csv"),
    ],
)
def test_export_names_are_safe(slug, expected):
    from types import SimpleNamespace

    from risk.exports.names import export_filename

    assert export_filename(SimpleNamespace(slug=slug, name=""), "qra-table", "csv") == expected


HOSTILE_NAME = '=HYPERLINK("http://evil.invalid/?"&A1, "click")'


@pytest.fixture
def hostile(analysed):
    """The analysed site with its first section, its site and a class named like formulas."""
    from risk.models import Site, TrailSection, VolumeClass

    TrailSection.objects.filter(pk=analysed.sections[0].pk).update(name=HOSTILE_NAME)
    Site.objects.filter(pk=analysed.site.pk).update(name="@SUM(1+1)")
    first = VolumeClass.objects.filter(site=analysed.site).order_by("order").first()
    VolumeClass.objects.filter(pk=first.pk).update(label="+1-2")
    analysed.site.refresh_from_db()
    return analysed


def test_formulas_in_names_reach_the_csv_files_as_quoted_text(client, hostile):
    site = hostile.site
    for stem in ("qra-table", "fn-curves"):
        content, _ = _download(client, f"/api/sites/{site.pk}/{stem}.csv", "text/csv")
        rows = csv_rows(content)
        names = {r["section"] for r in rows if r["section_id"] == str(hostile.sections[0].pk)}
        assert names == {"'" + HOSTILE_NAME}, stem
        for row in rows:
            for value in row.values():
                assert not value.startswith(("=", "@", "+", "\t", "\r")), (stem, row)
        assert csv_metadata(content)["site"] == "@SUM(1+1)"  # after '# ': not a formula
    rows = csv_rows(client.get(f"/api/sites/{site.pk}/qra-table.csv").content)
    assert "'+1-2" in {r["volume_class"] for r in rows}


def test_formulas_in_names_reach_the_xlsx_as_text_cells(client, hostile):
    from openpyxl import load_workbook

    site = hostile.site
    content, _ = _download(
        client,
        f"/api/sites/{site.pk}/qra-table.xlsx",
        "application/vnd.openxmlformats-officedocument.spreadsheetml.sheet",
    )
    workbook = load_workbook(io.BytesIO(content))
    cells = [cell for sheet in workbook for row in sheet.iter_rows() for cell in row]
    assert not [c.coordinate for c in cells if c.data_type == "f"]
    hostile_cells = [c for c in cells if c.value in (HOSTILE_NAME, "@SUM(1+1)", "+1-2")]
    assert {c.value for c in hostile_cells} == {HOSTILE_NAME, "@SUM(1+1)", "+1-2"}
    assert all(c.data_type == "s" and c.quotePrefix for c in hostile_cells)
    risk = [c for c in workbook["qra-table"][2] if isinstance(c.value, float)]
    assert risk and all(c.data_type == "n" for c in risk)  # numbers stay numbers


def test_the_csv_opens_with_its_metadata_as_comment_lines(client, analysed):
    site = analysed.site
    content, _ = _download(client, f"/api/sites/{site.pk}/qra-table.csv", "text/csv")
    meta = csv_metadata(content)
    assert meta["site"] == site.name and meta["analysis"] == str(analysed.analysis.pk)
    assert meta["analysis finished"].startswith(str(analysed.analysis.finished.date()))
    assert {"magnitude-frequency table version", "simulator version", "units"} <= set(meta)
    assert meta["simulator version"].startswith("rockrisk ")
    first = content.decode().splitlines()[len(meta)]
    assert first.startswith("row,section_id,section,")


def test_per_section_files_carry_the_section_name(client, analysed):
    from django.utils.text import slugify

    site, section = analysed.site, analysed.sections[1]
    for stem, fmt, media in (
        ("qra-table", "csv", "text/csv"),
        ("qra-table", "xlsx", "application/vnd.openxmlformats"),
        ("fn-curves", "csv", "text/csv"),
    ):
        _, whole = _download(client, f"/api/sites/{site.pk}/{stem}.{fmt}", media)
        _, mine = _download(
            client, f"/api/sites/{site.pk}/{stem}.{fmt}?section={section.pk}", media
        )
        assert whole == f"testhang-{stem}.{fmt}"
        assert mine == f"testhang-{slugify(section.name)}-{stem}.{fmt}" != whole
    other = client.get(f"/api/sites/{site.pk}/qra-table.csv?section=999999")
    assert other.status_code == 404


@pytest.mark.parametrize(
    ("name", "expected"),
    [
        ("Upper trail / Oberer Weg", "testhang-upper-trail-oberer-weg-qra-table.csv"),
        ('../x"; filename=a.exe', "testhang-x-filenameaexe-qra-table.csv"),
        ("Sentier d'Été", "testhang-sentier-dete-qra-table.csv"),
        ("山道", "testhang-section-7-qra-table.csv"),
    ],
)
def test_section_file_names_are_safe(name, expected):
    from types import SimpleNamespace

    from risk.exports.names import section_filename

    site = SimpleNamespace(slug="testhang", name="")
    section = SimpleNamespace(pk=7, name=name)
    assert section_filename(site, section, "qra-table", "csv") == expected


def _weighted_summaries(analysed):
    """Give every scenario the weighted histograms of 1000 fragments per release (each
    standing for 3 real ones): many more than the stored sample of points."""
    from risk.analyses import deposits
    from risk.models import Scenario

    rng = np.random.default_rng(5)
    for scenario in Scenario.objects.filter(analysis=analysed.analysis):
        n = 1000 * scenario.releases_done
        rows = np.zeros(n, dtype=[("weight", "f8"), ("volume", "f8"), ("runout", "f8")])
        rows["weight"] = 3.0
        rows["volume"] = 10 ** rng.uniform(-4, 0, n)
        rows["runout"] = rng.uniform(0, 300, n)
        Scenario.objects.filter(pk=scenario.pk).update(
            deposit_summary=deposits.deposit_summary(rows)
        )


def test_deposit_statistics_count_every_release_with_its_weights(client, analysed):
    from risk.models import Deposit, Scenario

    _weighted_summaries(analysed)
    site = analysed.site
    body = client.get(f"/api/sites/{site.pk}/deposit-statistics/?fragmentation=1&fences=0").json()
    scenarios = Scenario.objects.filter(
        analysis=analysed.analysis, fragmentation=True, fences=False
    )
    releases = sum(s.releases_done for s in scenarios)
    assert body["releases"] == releases and body["weighted"] is True
    assert body["fragments"] == pytest.approx(3.0 * 1000 * releases)
    points = Deposit.objects.filter(scenario__in=scenarios).count()
    assert body["fragments"] > 100 * points  # not the sample of points
    shares = [share for _v, share in body["rbsd"]]
    assert shares[0] == pytest.approx(1.0) and shares == sorted(shares, reverse=True)
    # volumes uniform in log10 over [1e-4, 1]: half of the fragments are at least 1e-2 m3
    at = dict((round(np.log10(v), 2), s) for v, s in body["rbsd"])
    assert at[-2.0] == pytest.approx(0.5, abs=0.02)
    assert body["runout"][-1][1] == pytest.approx(0.0, abs=1e-9)


def test_the_deposit_points_say_they_are_a_sample(client, analysed, tmp_path):
    import pyogrio

    site = analysed.site
    body = client.get(f"/api/sites/{site.pk}/deposits/?fragmentation=1&fences=0").json()
    assert body["sample"]["weighted"] is False
    assert body["sample"]["description"].startswith("a sample of 25 releases per scenario")
    content, name = _download(
        client, f"/api/sites/{site.pk}/deposit-points.gpkg", "application/geopackage+sqlite3"
    )
    path = tmp_path / name
    path.write_bytes(content)
    meta = pyogrio.read_info(path)["layer_metadata"]
    description = {k.lower(): v for k, v in meta.items()}["description"]  # GDAL: any case
    assert "a sample of 25 releases per scenario" in description
    assert meta["sample_releases_per_scenario"] == "25"
    assert meta["maps_note"] == "every scenario releases in proportion to the source weights"
    index = client.get(f"/api/sites/{site.pk}/exports/").json()
    label = next(f["label"] for f in index["files"] if f["name"] == "deposit-points")
    assert "sample" in label


def test_the_report_shows_the_weighted_deposits_of_every_release(engineer_client, analysed):
    from risk.templatetags.report_numbers import sig

    _weighted_summaries(analysed)
    html = engineer_client.get(f"/analyses/{analysed.analysis.pk}/report/").content.decode()
    assert '<figure id="figure-deposits"' in html and "not a sample" in html
    table = html.split('id="deposit-statistics"', 1)[1].split("</table>", 1)[0]
    body = engineer_client.get(
        f"/api/sites/{analysed.site.pk}/deposit-statistics/?fragmentation=1&fences=1"
    ).json()
    assert f"<td>{body['releases']}</td><td>{sig(body['fragments'], 3)}</td>" in table
    assert "a sample of 25 releases per scenario" in html


def test_a_compromise_scenario_raster_says_it_is_the_allocation_mixture(client, analysed):
    import rasterio
    from rasterio.io import MemoryFile

    from risk.analyses.allocation import MIXTURE_NOTE

    scenario = analysed.scenarios[0]
    url = f"/api/scenarios/{scenario.pk}/rasters/deposit_volume.tif"
    plain = client.get(url)
    assert plain.status_code == 200 and "X-RockRisk-Maps-Note" not in plain
    scenario.parameters = {**(scenario.parameters or {}), "release_allocation": "compromise"}
    scenario.save(update_fields=["parameters"])
    flagged = client.get(url)
    assert flagged.status_code == 200 and flagged["X-RockRisk-Maps-Note"] == MIXTURE_NOTE
    with MemoryFile(flagged.content) as memory, memory.open() as dataset:
        tags = dataset.tags()
    assert tags["RELEASE_ALLOCATION"] == "compromise" and tags["MAPS_NOTE"] == MIXTURE_NOTE
    assert rasterio  # imported for MemoryFile's driver registration


def test_the_deposit_points_of_a_compromise_scenario_carry_the_maps_note(
    client, analysed, tmp_path
):
    # the GeoPackage says, as the API, the GeoTIFFs and the map do, that a non-proportional
    # allocation's points are its mixture, naming the configuration and the class (ADR 0017)
    import pyogrio

    from risk.analyses.allocation import MIXTURE_NOTE

    site = analysed.site
    scenario = analysed.analysis.scenarios.filter(fragmentation=True, fences=False).first()
    scenario.parameters = {**(scenario.parameters or {}), "release_allocation": "compromise"}
    scenario.save(update_fields=["parameters"])
    content, name = _download(
        client, f"/api/sites/{site.pk}/deposit-points.gpkg", "application/geopackage+sqlite3"
    )
    path = tmp_path / name
    path.write_bytes(content)
    note = pyogrio.read_info(path)["layer_metadata"]["maps_note"]
    assert MIXTURE_NOTE in note and scenario.volume_class.label in note
    assert note.count(MIXTURE_NOTE) == 1  # only the fragmental configuration without fences
