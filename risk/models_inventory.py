"""Inventories of rockfall events and magnitude-frequency fits (models)."""

__all__: list[str] = []
