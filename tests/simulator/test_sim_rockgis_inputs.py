"""The inputs that scripts/rockgis_side_by_side.py writes for the authors' code (RockGIS is
not run here: it is GPLv3 and stays outside the project; docs/adr/0009 has the numbers)."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from simulator import Material

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "rockgis_side_by_side.py"


@pytest.fixture(scope="module")
def sbs():
    spec = importlib.util.spec_from_file_location("rockgis_side_by_side", SCRIPT)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def read_grid(path):
    lines = path.read_text().splitlines()
    head = dict(line.split() for line in lines[:6])
    return head, np.loadtxt(lines[6:])


def test_ascii_grid_is_padded_and_cell_centred(sbs, tmp_path):
    z = np.arange(12.0).reshape(3, 4)
    z[1, 2] = np.nan
    sbs.write_ascii_grid(tmp_path / "dem.asc", z, x0=100.0, y0=50.0, cs=0.5)
    head, a = read_grid(tmp_path / "dem.asc")
    p = sbs.PAD
    assert int(head["ncols"]) == 4 + 2 * p and int(head["nrows"]) == 3 + 2 * p
    assert float(head["cellsize"]) == 0.5
    # the centre of our cell (row 0, col 0) is at (100.25, 49.75)
    xll, yll = float(head["xllcenter"]), float(head["yllcenter"])
    nrows = int(head["nrows"])
    assert xll + p * 0.5 == pytest.approx(100.25)
    assert yll + (nrows - 1 - p) * 0.5 == pytest.approx(49.75)
    inner = a[p:-p, p:-p]
    np.testing.assert_array_equal(inner[np.isfinite(z)], z[np.isfinite(z)])
    assert inner[1, 2] == sbs.NODATA
    assert np.all(a[:p] == sbs.NODATA) and np.all(a[:, -p:] == sbs.NODATA)


def test_parameter_file_is_read_key_by_key(sbs, tmp_path):
    folder = tmp_path / "rockgis_run"
    folder.mkdir()
    m = Material(kna=19.54, slope_var=0.5)
    par = sbs.rockgis_parameters(
        folder,
        m,
        threshold=0.3,
        vmin=8e-6,
        seed=1000,
        density=2650.0,
        stop_speed=0.5,
        dt=0.01,
        kt_rough=0.0,
        fragmentation=False,
    )
    text = par.read_text()
    sbs.check_parameter_lines(text)
    values = dict(line.split(" = ") for line in text.splitlines())
    assert values["Kna"] == "19.54" and values["SlopeVar"] == "0.5"
    assert values["Kta"] == str(m.et05) and values["DragCoeficient"] == "0.0"
    assert values["na1"] == "0.0"  # no fragmentation: no new area, r = 0
    assert values["r_variant"] == "0"  # the scale-invariant law
    with pytest.raises(ValueError, match="would read"):
        sbs.check_parameter_lines("DEM_path = /data/Kna/dem.asc\n")


def test_sources_file(sbs, tmp_path):
    sbs.rockgis_sources(tmp_path, (1.5, 2.5), 6.56, (0.0, -0.2, 0.0), [0.5, 0.25])
    lines = (tmp_path / "src.txt").read_text().splitlines()
    assert lines[0] == "##" and lines[-1] == "%%"
    assert "Hz = 6.56" in lines and "NumBlocks = 0" in lines and "Vy = -0.2" in lines
    assert lines[-2] == "0.5,0.25"
