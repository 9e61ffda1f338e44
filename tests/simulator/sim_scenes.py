"""Terrains built in code for the simulator tests (no Django, no files)."""

import numpy as np

from simulator import Material, Terrain


def plane(slope_deg=30.0, nx=120, ny=40, cs=1.0, z0=0.0, crs="EPSG:2056", nodata=None):
    """A plane falling towards +x at ``slope_deg``; origin (0, ny*cs)."""
    x = (np.arange(nx) + 0.5) * cs
    z = z0 + (nx * cs - x) * np.tan(np.radians(slope_deg))
    return Terrain.from_array(
        np.tile(z, (ny, 1)), origin_x=0.0, origin_y=ny * cs, cell_size=cs, crs=crs, nodata=nodata
    )


def profile(slope_deg=40.0, slope_len=60.0, flat_len=60.0, ny=30, cs=1.0):
    """A planar slope of horizontal length slope_len falling to +x, then a flat runout."""
    nx = int(round((slope_len + flat_len) / cs))
    x = (np.arange(nx) + 0.5) * cs
    z = np.where(x < slope_len, (slope_len - x) * np.tan(np.radians(slope_deg)), 0.0)
    return Terrain.from_array(
        np.tile(z, (ny, 1)), origin_x=0.0, origin_y=ny * cs, cell_size=cs, crs="EPSG:2056"
    )


SMOOTH = Material(slope_var=0.0, aspect_var=0.0)
