"""Materials per land-cover class of a site from the library: the conversion every
simulation uses (risk.analyses.inputs), the service that sets them, ``site_import --materials``
and the admin's materials page. Bad entries name the file (or form), the class and the field,
and write nothing."""

from __future__ import annotations

import dataclasses
import json
from io import StringIO

import numpy as np
import pytest
from django.core.exceptions import ValidationError
from django.core.management import CommandError, call_command

from risk.core.parameters import simulation_params, site_materials
from risk.models import Site
from risk.sites import services
from risk.sites.selectors import site_landcover_classes
from simulator import Material, ParameterError, materials
from tests.risk import factories as f

pytestmark = pytest.mark.django_db

MAPPING_YAML = """\
# class -> material, as simulator/landcover/authume.yaml
default: rockrisk-default
classes:
  1: rockyfor3d-soil2
  2: {material: rockyfor3d-soil5, overrides: {rolling_friction: 0.25}}
  3: rockyfor3d-soil4
"""


def zones() -> np.ndarray:
    """Classes 1, 2, 3 in bands down the DEM; column 0 is nodata (0)."""
    z = np.ones((f.HEIGHT, f.WIDTH), dtype="uint8")
    z[20:40] = 2
    z[40:] = 3
    z[:, 0] = 0
    return z


@pytest.fixture
def landcover_path(tmp_path):
    folder = tmp_path / "input"
    folder.mkdir(exist_ok=True)
    return f.write_geotiff(folder / "lc.tif", dtype="uint8", nodata=0, data=zones())


@pytest.fixture
def lc_site(dem_path, landcover_path):
    return services.site_create(
        name="Quarry", dem_path=dem_path, landcover_path=landcover_path, parameters={}
    )


# --- the conversion --------------------------------------------------------------------------


def test_site_parameters_name_library_presets_with_overrides_or_give_material_fields():
    parameters = {
        "materials": {
            "1": "rockyfor3d-soil2",
            "2": {"material": "rockyfor3d-soil5", "overrides": {"rolling_friction": 0.25}},
            "3": {"kna": 18.0, "rolling_friction": 0.3},
        },
        "default_material": "thesis-foj",
        "dt": 0.01,
    }
    params, _ = simulation_params(parameters, [1.0])
    assert params.materials[1] == materials.get("rockyfor3d-soil2")
    soil5 = materials.get("rockyfor3d-soil5")
    assert params.materials[2] == dataclasses.replace(soil5, rolling_friction=0.25)
    assert params.materials[2].kna == soil5.kna != Material().kna  # the preset's own kna kept
    assert params.materials[3] == Material(kna=18.0, rolling_friction=0.3)
    assert params.default_material == materials.get("thesis-foj")
    assert params.dt == 0.01
    # without a default: the library's default (what Material() is since ADR 0009)
    plain, _ = simulation_params({}, [1.0])
    assert plain.default_material == materials.get(materials.DEFAULT) == Material()
    assert plain.materials == {}
    # the mapping file's form and the parameters' form resolve alike
    from_file = materials.mapping_from_dict(
        {"classes": {1: "rockyfor3d-soil2"}, "default": "thesis-foj"}
    )
    assert site_materials(parameters).classes[1] == from_file.classes[1]
    assert site_materials(parameters).default == from_file.default


@pytest.mark.parametrize(
    "entry, message",
    [
        ("granite", r"class 3: unknown material 'granite'"),
        (
            {"material": "rockyfor3d-soil4", "overrides": {"rolling": 1}},
            r"class 3: unknown "
            r"Material field\(s\) \['rolling'\] in overrides",
        ),
        ({"rolling": 1.0}, r"class 3: unknown Material field\(s\) \['rolling'\]"),
        (
            {"material": "rockyfor3d-soil4", "overrides": {"rolling_friction": 2.5}},
            r"class 3: override Material.rolling_friction = 2.5 must be <= 2",
        ),
        ({"material": "rockyfor3d-soil4", "colour": "red"}, r"class 3: unknown key"),
    ],
)
def test_a_bad_entry_names_the_class_and_the_field(entry, message):
    with pytest.raises(ParameterError, match=message):
        simulation_params({"materials": {"3": entry}}, [1.0])


# --- the service ---------------------------------------------------------------------------


def test_materials_are_checked_against_the_raster_and_stored_as_given(lc_site):
    assert site_landcover_classes(lc_site) == [1, 2, 3]  # nodata 0 is not a class
    Site.objects.filter(pk=lc_site.pk).update(stale=False)
    entries = {"1": "rockyfor3d-soil2", "3": {"material": "rockyfor3d-soil4"}}
    site = services.site_materials_set(
        site=lc_site, materials=entries, default_material="rockrisk-frictionless"
    )
    site.refresh_from_db()
    assert site.parameters["materials"] == entries
    assert site.parameters["default_material"] == "rockrisk-frictionless"
    assert site.stale and site.stale_reasons[-1]["reason"] == "site parameters changed"
    before = dict(site.parameters)
    with pytest.raises(ValidationError, match=r"class 7 is not in the land-cover raster"):
        services.site_materials_set(site=site, materials={"7": "rockyfor3d-soil2"})
    with pytest.raises(ValidationError, match=r"class 2: unknown material 'bedrok'"):
        services.site_materials_set(
            site=site, materials={"1": "rockyfor3d-soil2", "2": "bedrok"}
        )
    site.refresh_from_db()
    assert site.parameters == before  # all or nothing


def test_a_site_without_land_cover_takes_only_a_default(site):
    with pytest.raises(ValidationError, match="need a land-cover raster"):
        services.site_materials_set(site=site, materials={"1": "rockyfor3d-soil2"})
    services.site_materials_set(site=site, materials={}, default_material="thesis-foj")
    site.refresh_from_db()
    assert site.parameters["default_material"] == "thesis-foj"
    assert "materials" not in site.parameters
    assert site_materials(site.parameters).default == materials.get("thesis-foj")


# --- manage.py site_import --materials --------------------------------------------------------


def test_site_import_maps_the_land_cover_classes_from_a_file(dem_path, landcover_path, tmp_path):
    mapping = tmp_path / "mapping.yaml"
    mapping.write_text(MAPPING_YAML)
    out = StringIO()
    call_command(
        "site_import",
        "--name",
        "Quarry",
        "--dem",
        str(dem_path),
        "--landcover",
        str(landcover_path),
        "--materials",
        str(mapping),
        stdout=out,
    )
    site = Site.objects.get(name="Quarry")
    assert site.parameters["materials"] == {
        "1": "rockyfor3d-soil2",
        "2": {"material": "rockyfor3d-soil5", "overrides": {"rolling_friction": 0.25}},
        "3": "rockyfor3d-soil4",
    }
    assert site.parameters["default_material"] == "rockrisk-default"
    params, _ = simulation_params(site.parameters, [1.0])
    assert params.materials[2].rolling_friction == 0.25
    assert params.materials[2].kna == materials.get("rockyfor3d-soil5").kna
    assert params.materials == materials.load_mapping(mapping).classes


@pytest.mark.parametrize(
    "text, message",
    [
        (
            MAPPING_YAML.replace("rockyfor3d-soil4", "rockyfor3d-soil9"),
            r"mapping.yaml: class 3: unknown material 'rockyfor3d-soil9'",
        ),
        (
            MAPPING_YAML.replace("rolling_friction: 0.25", "rolling_fricton: 0.25"),
            r"mapping.yaml: class 2: unknown Material field\(s\) \['rolling_fricton'\]",
        ),
        (
            MAPPING_YAML + "  8: rockyfor3d-soil6\n",
            r"mapping.yaml: class 8 is not in the land-cover raster \(its classes: \[1, 2, 3\]\)",
        ),
        (
            MAPPING_YAML + "  4: rockyfor3d-soil6\nslope_split: {2: {steeper_than_deg: 50, "
            "class: 4}}\n",
            r"'slope_split' is not supported by the site import yet",
        ),
        ("classes: [1, 2]\n", r"mapping.yaml: 'classes' must be a non-empty mapping"),
        ("classes: {1: rockyfor3d-soil2\n", r"mapping.yaml: cannot parse"),
    ],
)
def test_a_bad_mapping_file_names_the_file_the_class_and_the_field_and_writes_nothing(
    dem_path, landcover_path, tmp_path, media_root, text, message
):
    mapping = tmp_path / "mapping.yaml"
    mapping.write_text(text)
    args = ["site_import", "--name", "Quarry", "--dem", str(dem_path)]
    with pytest.raises(CommandError, match=message):
        call_command(*args, "--landcover", str(landcover_path), "--materials", str(mapping))
    assert not Site.objects.exists()
    assert not [p for p in media_root.rglob("*") if p.is_file()]


def test_site_import_materials_need_the_land_cover_and_one_place(
    dem_path, landcover_path, tmp_path
):
    mapping = tmp_path / "mapping.yaml"
    mapping.write_text(MAPPING_YAML)
    with pytest.raises(CommandError, match="give --landcover"):
        call_command(
            "site_import", "--name", "x", "--dem", str(dem_path), "--materials", str(mapping)
        )
    parameters = tmp_path / "p.json"
    parameters.write_text(json.dumps({"materials": {"1": {}}}))
    with pytest.raises(CommandError, match="give the materials in one place"):
        call_command(
            "site_import",
            "--name",
            "x",
            "--dem",
            str(dem_path),
            "--landcover",
            str(landcover_path),
            "--materials",
            str(mapping),
            "--parameters",
            str(parameters),
        )
    assert not Site.objects.exists()


# --- the admin -----------------------------------------------------------------------------


def _page(admin_client, site):
    response = admin_client.get(f"/admin/risk/site/{site.pk}/materials/")
    assert response.status_code == 200
    return response.content.decode()


def test_the_admin_picks_a_library_material_per_class_of_the_raster(admin_client, lc_site):
    page = _page(admin_client, lc_site)
    for code in (1, 2, 3):  # one select per class present in the raster, not for nodata 0
        assert f'name="class_{code}"' in page and f'name="overrides_{code}"' in page
    assert 'name="class_0"' not in page and 'name="default"' in page
    assert page.count('<option value="rockyfor3d-soil5"') == 4  # three classes + the default
    change = admin_client.get(f"/admin/risk/site/{lc_site.pk}/change/").content.decode()
    assert f"/admin/risk/site/{lc_site.pk}/materials/" in change
    response = admin_client.post(
        f"/admin/risk/site/{lc_site.pk}/materials/",
        {
            "class_1": "rockyfor3d-soil2",
            "overrides_1": "",
            "class_2": "rockyfor3d-soil5",
            "overrides_2": '{"rolling_friction": 0.25}',
            "class_3": "",
            "overrides_3": "",
            "default": "rockrisk-default",
            "default_overrides": "",
        },
    )
    assert response.status_code == 302
    lc_site.refresh_from_db()
    assert lc_site.parameters["materials"] == {
        "1": "rockyfor3d-soil2",
        "2": {"material": "rockyfor3d-soil5", "overrides": {"rolling_friction": 0.25}},
    }
    assert "default_material" not in lc_site.parameters  # the library's default: not stored
    params, _ = simulation_params(lc_site.parameters, [1.0])
    assert params.materials[2].rolling_friction == 0.25 and 3 not in params.materials
    # the saved choices are shown again
    page = _page(admin_client, lc_site)
    assert '<option value="rockyfor3d-soil2" selected>' in page
    assert "rolling_friction&quot;: 0.25" in page


@pytest.mark.parametrize(
    "post, message",
    [
        ({"overrides_2": '{"rolling_friction": 3.0}'}, "rolling_friction = 3.0 must be &lt;= 2"),
        ({"overrides_2": '{"rolling": 0.3}'}, "unknown Material field(s) [&#x27;rolling&#x27;]"),
        ({"overrides_2": "{rolling_friction: 0.3}"}, "class 2: the overrides are not JSON"),
        ({"class_3": "", "overrides_3": '{"kna": 20}'}, "class 3: pick a material to override"),
        ({"class_1": "granite"}, "Select a valid choice"),
    ],
)
def test_the_admin_refuses_a_bad_entry_and_saves_nothing(admin_client, lc_site, post, message):
    data = {
        "class_1": "rockyfor3d-soil2",
        "class_2": "rockyfor3d-soil5",
        "overrides_2": "",
        "class_3": "rockyfor3d-soil4",
        "default": "rockrisk-default",
        **post,
    }
    response = admin_client.post(f"/admin/risk/site/{lc_site.pk}/materials/", data)
    assert response.status_code == 200
    assert message in response.content.decode()
    lc_site.refresh_from_db()
    assert "materials" not in lc_site.parameters


def test_the_admin_without_land_cover_sets_the_default_material(admin_client, site):
    page = _page(admin_client, site)
    assert "no land-cover raster" in page and 'name="class_' not in page
    assert '<option value="rockrisk-default" selected>' in page
    response = admin_client.post(
        f"/admin/risk/site/{site.pk}/materials/",
        {"default": "rockyfor3d-soil4", "default_overrides": '{"rolling_friction": 0.3}'},
    )
    assert response.status_code == 302
    site.refresh_from_db()
    assert site.parameters["default_material"] == {
        "material": "rockyfor3d-soil4",
        "overrides": {"rolling_friction": 0.3},
    }
    assert site_materials(site.parameters).default.rolling_friction == 0.3
