"""Exceptions raised at the simulator's Python edge (kernels return status codes)."""


class SimulatorError(ValueError):
    """Base class of the simulator's input errors."""


class TerrainError(SimulatorError):
    """The DEM (or land-cover raster, or a point on it) cannot be used: CRS, transform, shape,
    nodata, a source point off the terrain."""


class ParameterError(SimulatorError):
    """A simulation parameter is out of range, of the wrong shape, or has the wrong unit."""
