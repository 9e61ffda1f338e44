"""The REST API of the risk app: DRF viewsets on a router, GeoJSON geometries."""
