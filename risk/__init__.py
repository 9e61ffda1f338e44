"""The RockRisk Django app: the risk domain and the fragment-aware QRA.

What belongs here: the GeoDjango models of sites, source areas, volume classes,
magnitude-frequency tables, vulnerability, trail sections, fences, scenarios and their results
(``models``); the functions that change state (``services``) and that read (``selectors``); the
pure QRA arithmetic (``qra``); Celery tasks that take ids and call services (``tasks``); the
REST API (``api/``); the admin; importers of rasters and vector layers. It uses the simulator
only through ``simulator``'s public API.
"""
