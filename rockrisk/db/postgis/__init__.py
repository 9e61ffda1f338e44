"""The PostGIS backend, taught one thing: columns of SRID 0 hold each site's own SRID.

See ``risk.fields`` and docs/adr/0002-one-srid-per-site.md. For a geometry column declared with
SRID 0 (PostGIS typmod 0: any SRID per row), values and lookup operands are passed as they are,
never wrapped in ``ST_Transform(..., 0)``; PostGIS itself then refuses to compare geometries of
different SRIDs, which is the guard we want.
"""
