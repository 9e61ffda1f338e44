"""Database backends of RockRisk."""
