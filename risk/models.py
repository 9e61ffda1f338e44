"""The app's one models module, as Django's app registry looks for it: every model of the risk
app, each defined in its sub-domain's ``models`` (docs/package-map.md).

Code inside ``risk/`` imports models from their sub-domain (``risk.sites.models``, ...), never
from here: this module imports every room, so importing it from a lower room would break the
layers.
"""

from risk.analyses.models import (
    Analysis,
    Chunk,
    ChunkOutput,
    Deposit,
    Scenario,
    ScenarioRaster,
    SectionChunkResult,
    SectionReach,
)
from risk.calibration.models import CalibrationEvaluation, CalibrationRun
from risk.core.models import StoredFile
from risk.inventory.models import (
    DepositFragment,
    FenceInterception,
    Inventory,
    InventoryEvent,
    MagnitudeFrequencyFit,
)
from risk.qra.models import RiskSnapshot
from risk.sites.models import (
    Fence,
    MagnitudeFrequencyRow,
    MagnitudeFrequencyTable,
    Site,
    SourceArea,
    TrailSection,
    VolumeClass,
    Vulnerability,
)

__all__ = [
    "Analysis",
    "CalibrationEvaluation",
    "CalibrationRun",
    "Chunk",
    "ChunkOutput",
    "Deposit",
    "DepositFragment",
    "Fence",
    "FenceInterception",
    "Inventory",
    "InventoryEvent",
    "MagnitudeFrequencyFit",
    "MagnitudeFrequencyRow",
    "MagnitudeFrequencyTable",
    "RiskSnapshot",
    "Scenario",
    "ScenarioRaster",
    "SectionChunkResult",
    "SectionReach",
    "Site",
    "SourceArea",
    "StoredFile",
    "TrailSection",
    "VolumeClass",
    "Vulnerability",
]
