"""Calibration runs of simulator parameters against an inventory event (models)."""

__all__: list[str] = []
