"""A synthetic Authume-like quarry (its DEM, zones and 41-block-like table written as the real
data set's files), shared by the simulator's field-data tests and the calibration's Celery
path: the real data are never needed (nor committed)."""

import csv

import numpy as np
import rasterio

from simulator import Terrain
from simulator import authume as A

CS = 0.5
X0, Y0 = 888000.0, 6671300.0  # top-left corner, EPSG:2154 metres


def quarry(nx=60, ny=120):
    """A north-facing-down quarry profile (falling towards -y): a 30 degree vegetated slope
    (class 1), a 10 m rock wall, a 6 m bench, a 6 m wall and a flat floor (class 2), a scree
    strip in the east (class 3); one nodata cell all round."""
    d = (np.arange(ny) + 0.5) * CS  # m from the north edge
    z = np.where(d < 14.0, 40.0 - d * np.tan(np.radians(30.0)), 0.0)
    top = 40.0 - 14.0 * np.tan(np.radians(30.0))
    z = np.where((d >= 14.0) & (d < 15.0), top - 10.0 * (d - 14.0), z)  # wall 1
    z = np.where((d >= 15.0) & (d < 21.0), top - 10.0, z)  # bench
    z = np.where((d >= 21.0) & (d < 22.0), top - 10.0 - 6.0 * (d - 21.0), z)  # wall 2
    z = np.where(d >= 22.0, top - 16.0 - 0.01 * (d - 22.0), z)  # floor
    elev = np.tile(z[:, None], (1, nx))
    zones = np.where(d < 14.0, 1, 2)[:, None] * np.ones((1, nx), dtype=np.uint8)
    zones[:, -12:] = np.where(d[:, None] < 30.0, 3, zones[:, -12:])
    elev[[0, -1], :] = -9999.0
    elev[:, [0, -1]] = -9999.0
    zones = zones.astype(np.uint8)
    zones[elev == -9999.0] = 0
    return elev, zones


def synthetic_data(n_blocks=12) -> A.AuthumeData:
    elev, zones = quarry()
    t = Terrain.from_array(
        elev,
        origin_x=X0,
        origin_y=Y0,
        cell_size=CS,
        crs="EPSG:2154",
        nodata=-9999.0,
        landcover=zones,
    )
    rng = np.random.default_rng(5)
    mass = rng.uniform(260.0, 2000.0, n_blocks)
    dims = np.stack(
        [
            rng.uniform(0.6, 1.2, n_blocks),
            rng.uniform(0.5, 0.9, n_blocks),
            rng.uniform(0.4, 0.7, n_blocks),
        ],
        axis=1,
    )
    release = (X0 + 15.0, Y0 - 3.0)
    # "measured" stops: half on the bench (runout ~15 m), half on the floor (~25-35 m)
    runout = np.r_[
        rng.uniform(13.0, 17.0, n_blocks // 2), rng.uniform(22.0, 35.0, n_blocks - n_blocks // 2)
    ]
    stops = np.stack([release[0] + rng.uniform(-2, 2, n_blocks), release[1] - runout], axis=1)
    return A.AuthumeData(
        terrain=t,
        mass_kg=mass,
        dims_m=dims,
        release_point=release,
        release_height=6.56,
        stops=stops,
        source="synthetic",
    )


def write_data_folder(folder, data: A.AuthumeData, *, release_x=None):
    folder.mkdir(parents=True, exist_ok=True)
    t = data.terrain
    profile = dict(
        driver="GTiff",
        width=t.shape[1],
        height=t.shape[0],
        count=1,
        crs="EPSG:2154",
        transform=t.transform,
    )
    with rasterio.open(
        folder / A.DATA_FILES[0], "w", dtype="float32", nodata=-9999.0, **profile
    ) as dst:
        dst.write(np.where(np.isfinite(t.elevation), t.elevation, -9999.0).astype("float32"), 1)
    with rasterio.open(folder / A.DATA_FILES[1], "w", dtype="uint8", nodata=0, **profile) as dst:
        dst.write(t.landcover.astype("uint8"), 1)
    with open(folder / A.DATA_FILES[2], "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(
            [
                "block",
                "mass_kg",
                "L1_m",
                "L2_m",
                "L3_m",
                "release_x",
                "release_y",
                "release_z",
                "release_height_above_dem_m",
                "stop_x",
                "stop_y",
                "stop_z_dem",
                "runout_horizontal_m",
            ]
        )
        for i in range(data.n_blocks):
            rx = data.release_point[0] if release_x is None or i == 0 else release_x
            w.writerow(
                [
                    i + 1,
                    data.mass_kg[i],
                    *data.dims_m[i],
                    rx,
                    data.release_point[1],
                    0.0,
                    data.release_height,
                    *data.stops[i],
                    0.0,
                    data.field_runout[i],
                ]
            )


def compare_with_reference(t, rel, p, fragmentation, seed, n):
    """Run ``n`` releases with the kernel and with the pure-Python reference
    (``sim_reference``) and assert that their deposits and step counts agree; returns the
    kernel's result."""
    import sim_reference as ref

    from simulator import simulate

    r = simulate(t, rel, p, fragmentation=fragmentation, seed=seed, n_releases=n)
    P = p.kernel_dict(fragmentation, release_volume=float(np.sum(rel.volumes)))
    m = p.default_material.as_kernel_dict()
    x0, y0 = t.origin
    steps_ref = 0
    rows = []
    for k in range(n):
        out, steps = ref.simulate_release(
            t.elevation,
            x0,
            y0,
            t.cell_size,
            t.grad_max,
            rel.points,
            rel.volumes,
            rel.height,
            rel.velocity,
            rel.spin,
            rel.jitter,
            rel.speed_jitter,
            rel.spin_jitter,
            P,
            m,
            seed,
            k,
            t.slope_tiles(8) if p.adaptive else None,
            levers=rel.levers,
        )
        rows += [(k,) + o for o in out]
        steps_ref += steps
    d = r.deposits
    assert len(d) == len(rows)
    rows = np.array(rows, dtype=float)
    np.testing.assert_array_equal(d["release"], rows[:, 0])
    np.testing.assert_array_equal(d["fragment"], rows[:, 5])
    np.testing.assert_array_equal(d["parent"], rows[:, 6])
    np.testing.assert_array_equal(d["generation"], rows[:, 7])
    np.testing.assert_array_equal(d["status"], rows[:, 8])
    np.testing.assert_allclose(d["volume"], rows[:, 4], rtol=1e-12)
    np.testing.assert_allclose(d["x"], rows[:, 1], rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose(d["y"], rows[:, 2], rtol=1e-9, atol=1e-7)
    np.testing.assert_allclose(d["z"], rows[:, 3], rtol=1e-9, atol=1e-7)
    assert r.stats["steps"] == steps_ref
    return r
