"""GeoDjango on the real PostGIS: a geometry in a projected SRID saved, read back, and queried.

The probe model is created inside the test's transaction (PostgreSQL DDL is transactional), so
nothing is left behind.
"""

import pytest
from django.contrib.gis.db import models
from django.contrib.gis.geos import LineString, Point, Polygon
from django.db import connection

from risk.fields import SiteLineStringField


class TrailProbe(models.Model):
    name = models.CharField(max_length=40)
    geom = SiteLineStringField()
    fixed = models.PointField(srid=2056, null=True)

    class Meta:
        app_label = "risk"
        db_table = "test_trail_probe"


@pytest.fixture
def probe_table(db):
    with connection.schema_editor() as editor:
        editor.create_model(TrailProbe)
    yield TrailProbe


def test_round_trip_keeps_the_projected_srid_and_coordinates(probe_table):
    line = LineString((2600000.0, 1200000.0), (2600100.0, 1200050.0), srid=2056)
    saved = probe_table.objects.create(name="lv95", geom=line)
    other = probe_table.objects.create(
        name="austria", geom=LineString((100.0, 200.0), (150.0, 260.0), srid=31287)
    )
    back = probe_table.objects.get(pk=saved.pk)
    assert back.geom.srid == 2056
    assert back.geom.coords == line.coords
    assert probe_table.objects.get(pk=other.pk).geom.srid == 31287


def test_postgis_evaluates_spatial_queries_in_metres(probe_table):
    probe_table.objects.create(
        name="near", geom=LineString((2600000.0, 1200000.0), (2600100.0, 1200000.0), srid=2056)
    )
    probe_table.objects.create(
        name="far", geom=LineString((2600000.0, 1200500.0), (2600100.0, 1200500.0), srid=2056)
    )
    point = Point(2600050.0, 1200010.0, srid=2056)
    within_20m = probe_table.objects.filter(geom__dwithin=(point, 20.0)).values_list(
        "name", flat=True
    )
    assert list(within_20m) == ["near"]
    box = Polygon.from_bbox((2600040.0, 1200400.0, 2600060.0, 1200600.0))
    box.srid = 2056
    assert list(
        probe_table.objects.filter(geom__intersects=box).values_list("name", flat=True)
    ) == ["far"]


def test_fixed_srid_column_transforms_on_the_way_in(probe_table):
    wgs84 = Point(7.4386, 46.9511, srid=4326)  # Bern
    row = probe_table.objects.create(
        name="x", geom=LineString((0.0, 0.0), (1.0, 1.0), srid=2056), fixed=wgs84
    )
    row.refresh_from_db()
    assert row.fixed.srid == 2056
    assert row.fixed.x == pytest.approx(2600000, abs=1000)
    assert row.fixed.y == pytest.approx(1200000, abs=1000)


def test_a_geometry_without_srid_is_refused(probe_table):
    with pytest.raises(ValueError, match="needs an SRID"):
        probe_table.objects.create(name="bad", geom=LineString((0.0, 0.0), (1.0, 1.0)))
