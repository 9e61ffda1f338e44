"""RockRisk's rockfall trajectory simulator: a pure library (no Django).

Lumped-mass blocks fly exact ballistic arcs over a bilinear DEM, rebound after Gischig et al.
(2015) with Wyllie's K_n, and may break by the RockGIS fractal fragmentation law (Matas et al.
2020; thesis ch. 4). Results are deterministic per (seed, release) whatever the chunking.

Public API (see ``docs/simulator-api.md``)::

    from simulator import (Terrain, Material, SimulationParams, Releases, Fence, ControlLine,
                           simulate, merge_results, SimulationResult, TerrainError,
                           ParameterError, STATUS_STOPPED, STATUS_FENCE, STATUS_EXITED,
                           STATUS_LIMIT, check_grid, check_same_grid, GRID_TOLERANCE,
                           SAME_GRID_TOLERANCE, release_cells, chunk_points, batch_layout,
                           release_weights, Allocation, compromise_allocation,
                           Splitting, CloneWorlds)
"""

from simulator.core import simulate
from simulator.errors import ParameterError, SimulatorError, TerrainError
from simulator.params import (
    MAX_FRAGMENTS_PER_BREAK,
    ControlLine,
    Fence,
    Material,
    Releases,
    SimulationParams,
    check_fragment_count,
)
from simulator.result import (
    CROSSING_DTYPE,
    DEPOSIT_DTYPE,
    FENCE_EVENT_DTYPE,
    STATUS_EXITED,
    STATUS_FENCE,
    STATUS_LIMIT,
    STATUS_NAMES,
    STATUS_STOPPED,
    SimulationResult,
    merge_results,
)
from simulator.sources import batch_layout, chunk_points, release_cells, release_weights
from simulator.splitting import CloneWorlds, Splitting
from simulator.strata import ALLOCATIONS, Allocation, compromise_allocation
from simulator.terrain import (
    GRID_TOLERANCE,
    SAME_GRID_TOLERANCE,
    Terrain,
    check_grid,
    check_same_grid,
)

__all__ = [
    "Terrain",
    "check_grid",
    "check_same_grid",
    "GRID_TOLERANCE",
    "SAME_GRID_TOLERANCE",
    "Material",
    "SimulationParams",
    "Releases",
    "Fence",
    "ControlLine",
    "simulate",
    "check_fragment_count",
    "MAX_FRAGMENTS_PER_BREAK",
    "merge_results",
    "SimulationResult",
    "TerrainError",
    "ParameterError",
    "SimulatorError",
    "STATUS_STOPPED",
    "STATUS_FENCE",
    "STATUS_EXITED",
    "STATUS_LIMIT",
    "STATUS_NAMES",
    "DEPOSIT_DTYPE",
    "CROSSING_DTYPE",
    "FENCE_EVENT_DTYPE",
    "batch_layout",
    "chunk_points",
    "release_cells",
    "release_weights",
    "ALLOCATIONS",
    "Allocation",
    "compromise_allocation",
    "Splitting",
    "CloneWorlds",
]
