from django.contrib.gis.db.backends.postgis.base import DatabaseWrapper as PostGISWrapper
from django.contrib.gis.db.backends.postgis.operations import PostGISOperations


class SiteSRIDOperations(PostGISOperations):
    def get_geom_placeholder(self, f, value, compiler):
        if getattr(f, "srid", None) == 0:
            if hasattr(value, "as_sql"):
                return "%s"
            return "%s"
        return super().get_geom_placeholder(f, value, compiler)


class DatabaseWrapper(PostGISWrapper):
    ops_class = SiteSRIDOperations

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.ops = SiteSRIDOperations(self)
