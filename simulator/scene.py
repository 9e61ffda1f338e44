"""Scene files (YAML): a terrain (GeoTIFF or synthetic), releases, parameters, fences, lines.

A scene is a plain mapping::

    name: example
    terrain:
      dem: dem.tif                 # a GeoTIFF, relative to the scene file (landcover: optional)
      # slope_split: {2: {steeper_than_deg: 50, class: 4}}   # optional, with a landcover:
      #   its cells of class 2 steeper than 50 deg become class 4 (simulator.materials)
      # footprint: {radius: 0.5, refine: 3}   # optional: the ground under a block of that
      #   footprint radius (m), before slope_split (simulator.footprint, docs/adr/0023)
      # or a synthetic profile falling towards +x, uniform across y:
      synthetic:
        crs: EPSG:2056
        cell_size: 1.0             # m
        width: 100.0               # m (y extent)
        origin: [0.0, 100.0]       # m, top-left corner (default [0, width])
        segments:                  # from the top, each {length: m} or {drop: m}, slope_deg
          - {length: 200.0, slope_deg: 40.0}
          - {length: 150.0, slope_deg: 0.0}
    releases:
      points: [[5.0, 50.0]]        # m; or area: {polygon: [[x, y], ...], n_points: 50}
      volumes: [1.0]               # m3 (an IBSD: blocks released together)
      height: 1.0                  # m above ground
      velocity: [0, 0, 0]          # m/s
      spin: [0, 0, 0]              # rad/s
      jitter: 0.5                  # m
      speed_jitter: 0.2            # m/s
      spin_jitter: 0.2             # rad/s
    params: {dt: 0.01, stop_speed: 0.5, ..., default_material: {...}, materials: {1: {...}}}
    fences: [{coords: [[x, y], ...], height: 3.0, capacity_kj: 500.0, enabled: true}]
    control_lines: [{coords: [[x, y], ...], name: trail}]
    run: {n_releases: 1000, seed: 42, fragmentation: true, keep_trajectories: 10}

Coordinates of a synthetic terrain are in its CRS: x from ``origin[0]`` downslope, y from
``origin[1] - width`` to ``origin[1]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from simulator import materials
from simulator.errors import ParameterError, TerrainError
from simulator.footprint import footprint_terrain
from simulator.params import ControlLine, Fence, Material, Releases, SimulationParams
from simulator.terrain import Terrain

__all__ = ["Scene", "load_scene", "profile_terrain"]

SCENE_DIR = Path(__file__).parent / "scenes"


def profile_terrain(
    segments, *, cell_size=1.0, width=100.0, origin=None, crs="EPSG:2056", top=None
) -> Terrain:
    """A 2.5-D profile terrain: piecewise planar slopes falling towards +x, uniform in y.

    Parameters
    ----------
    segments : list of dict
        From the top: ``{"length": m, "slope_deg": deg}`` (horizontal length) or
        ``{"drop": m, "slope_deg": deg}`` (height difference).
    cell_size, width : float
        m.
    origin : (x0, y0), optional
        Top-left corner, m (default (0, width)).
    top : float, optional
        Height of the top, m (default: the total drop, so the lowest point is at 0).
    """
    xs, zs = [0.0], [0.0]
    for seg in segments:
        slope = float(seg.get("slope_deg", 0.0))
        if not -89.0 <= slope <= 89.0:
            raise ParameterError(f"segment slope_deg = {slope} must be within [-89, 89] deg")
        t = np.tan(np.radians(slope))
        if "length" in seg:
            length = float(seg["length"])
        elif "drop" in seg:
            if t == 0:
                raise ParameterError("a flat segment needs a length, not a drop")
            length = float(seg["drop"]) / t
        else:
            raise ParameterError(f"segment {seg} needs a length or a drop (m)")
        if not length > 0:
            raise ParameterError(f"segment length must be > 0 m, got {length}")
        xs.append(xs[-1] + length)
        zs.append(zs[-1] - length * t)
    xs, zs = np.array(xs), np.array(zs)
    zs += (top if top is not None else 0.0) - (zs.min() if top is None else 0.0)
    nx = int(np.ceil(xs[-1] / cell_size))
    ny = int(np.ceil(width / cell_size))
    xc = (np.arange(nx) + 0.5) * cell_size
    row = np.interp(xc, xs, zs)
    x0, y0 = (0.0, ny * cell_size) if origin is None else (float(origin[0]), float(origin[1]))
    return Terrain.from_array(
        np.tile(row, (ny, 1)), origin_x=x0, origin_y=y0, cell_size=cell_size, crs=crs
    )


def _material(d) -> Material:
    if d is None:
        return Material()
    if not isinstance(d, dict):
        raise ParameterError(f"a material must be a mapping, got {d!r}")
    try:
        return Material(**d)
    except TypeError as exc:
        raise ParameterError(f"unknown material parameter: {exc}") from None


@dataclass
class Scene:
    """Everything :func:`simulator.simulate` needs, read from a scene file."""

    name: str
    terrain: Terrain
    releases: Releases
    params: SimulationParams
    fences: list = field(default_factory=list)
    control_lines: list = field(default_factory=list)
    run: dict = field(default_factory=dict)
    source: dict = field(default_factory=dict)

    def simulate(self, **overrides):
        """Run the scene (``run`` settings, overridden by keyword arguments)."""
        from simulator.core import simulate

        kw = dict(
            fragmentation=True,
            seed=0,
            release_start=0,
            n_releases=len(self.releases.points),
            keep_trajectories=0,
        )
        kw.update({k: v for k, v in self.run.items() if k in kw})
        kw.update(overrides)
        return simulate(
            self.terrain,
            self.releases,
            self.params,
            fences=self.fences,
            control_lines=self.control_lines,
            **kw,
        )


def scene_from_dict(d: dict, base: Path | None = None) -> Scene:
    """Build a :class:`Scene` from a mapping (paths relative to ``base``)."""
    if not isinstance(d, dict):
        raise ParameterError("a scene must be a mapping")
    base = Path(base) if base is not None else Path.cwd()
    tr = d.get("terrain")
    if not isinstance(tr, dict):
        raise ParameterError("the scene needs a 'terrain' mapping (dem: or synthetic:)")
    if "dem" in tr:
        dem = Path(tr["dem"])
        dem = dem if dem.is_absolute() else base / dem
        lc = tr.get("landcover")
        if lc is not None:
            lc = Path(lc) if Path(lc).is_absolute() else base / lc
        terrain = Terrain.from_geotiff(dem, landcover=lc)
    elif "synthetic" in tr:
        s = dict(tr["synthetic"])
        kind = s.pop("kind", "profile")
        if kind == "plane":
            s["segments"] = [
                {"length": s.pop("length", 100.0), "slope_deg": s.pop("slope_deg", 30.0)}
            ]
        elif kind != "profile":
            raise ParameterError(f"unknown synthetic terrain kind {kind!r} (plane, profile)")
        terrain = profile_terrain(**s)
    else:
        raise TerrainError("terrain needs 'dem' (a GeoTIFF) or 'synthetic'")
    # the footprint first, as a mapping's split_terrain of a footprint terrain does
    terrain = _slope_split(_footprint(terrain, tr.get("footprint")), tr.get("slope_split"))
    r = dict(d.get("releases") or {})
    if "area" in r:
        area = r.pop("area")
        releases = Releases.from_area(
            area["polygon"], int(area["n_points"]), seed=int(area.get("seed", 0)), **r
        )
    else:
        if "points" not in r:
            raise ParameterError("releases need points (or an area)")
        releases = Releases(**r)
    p = dict(d.get("params") or {})
    p["default_material"] = _material(p.get("default_material"))
    p["materials"] = {int(k): _material(v) for k, v in (p.get("materials") or {}).items()}
    try:
        params = SimulationParams(**p)
    except TypeError as exc:
        raise ParameterError(f"unknown simulation parameter: {exc}") from None
    fences = [Fence(**f) for f in (d.get("fences") or [])]
    lines = [ControlLine(**c) for c in (d.get("control_lines") or [])]
    return Scene(
        name=str(d.get("name", "scene")),
        terrain=terrain,
        releases=releases,
        params=params,
        fences=fences,
        control_lines=lines,
        run=dict(d.get("run") or {}),
        source=d,
    )


def _slope_split(terrain: Terrain, value) -> Terrain:
    """``terrain`` with its land cover split by the scene's ``terrain.slope_split`` (the form of
    a land-cover mapping's, ``simulator.materials.parse_slope_split``)."""
    rules = materials.parse_slope_split(value, where="terrain.slope_split")
    if not rules:
        return terrain
    if terrain.landcover is None:
        raise ParameterError("terrain.slope_split splits land-cover classes: give a landcover")
    return terrain.with_landcover(
        materials.split_by_slope(terrain.landcover, terrain.slope_deg(), rules)
    )


def _footprint(terrain: Terrain, value) -> Terrain:
    """``terrain`` as the ground under a block's footprint (``terrain.footprint``:
    {radius: m, refine: n (default 3)}; :func:`simulator.footprint.footprint_terrain`)."""
    if value is None:
        return terrain
    if not isinstance(value, dict) or "radius" not in value or \
            not set(value) <= {"radius", "refine"}:
        raise ParameterError(f"terrain.footprint is {{radius: m, refine: n}}, got {value!r}")
    return footprint_terrain(terrain, value["radius"], value.get("refine", 3))


def load_scene(path) -> Scene:
    """Read a scene YAML file (a bare name like ``foj`` means ``simulator/scenes/foj.yaml``)."""
    path = Path(path)
    if not path.exists() and not path.suffix and (SCENE_DIR / f"{path}.yaml").exists():
        path = SCENE_DIR / f"{path}.yaml"
    if not path.exists():
        raise ParameterError(f"scene file not found: {path}")
    with open(path) as fh:
        d = yaml.safe_load(fh)
    return scene_from_dict(d, base=path.parent)
