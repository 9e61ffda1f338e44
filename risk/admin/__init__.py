"""The admin of the risk domain, one module per sub-domain: thin; validation is the models'
``clean()`` and the validators the services use; writes that need more than one row go
through the services.

Geometries are edited as text (EWKT such as ``SRID=2056;LINESTRING(...)`` or GeoJSON, which
is WGS84 unless it names a crs): no web map widget, the admin works offline
(``risk.admin.base``). Django's admin autodiscovery imports this package; the modules below
register their models.
"""

from risk.admin import (  # noqa: F401 - registers
    analyses,
    calibration,
    frequencies,
    inventory,
    materials,
    qra,
    sites,
)
