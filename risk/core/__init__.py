"""The floor of the risk app: what every sub-domain may use and that uses none of them.

``status`` (the one life cycle of runs), ``validators`` (rules shared by the models' ``clean()``,
the services and the importers), ``files`` and ``ogr`` (the checks of the files read from the
server: local path, size limit, OGR layer), ``jsonkeys`` (how the JSON columns key ``{f: ...}``),
``services`` (``validated_save``, the one way the services save a row) and ``queue`` (the
services send Celery tasks by registered name through it, after commit). The geometry fields
stay in ``risk.fields``: the migrations import them by that path.
"""
