"""The pages and the map images (docs/risk-design.md: map images are served by the front end)."""

from django.urls import path

from . import maps, views

app_name = "frontend"

urlpatterns = [
    path("", views.site_list, name="site-list"),
    path("sites/<int:site_id>/", views.site_map, name="site-map"),
    path("analyses/<int:analysis_id>/report/", views.analysis_report, name="analysis-report"),
    path("maps/sites/<int:site_id>/hillshade.png", maps.hillshade_png, name="hillshade-png"),
    path("maps/sites/<int:site_id>/hillshade.json", maps.hillshade_json, name="hillshade-json"),
    path("maps/sites/<int:site_id>/rasters.json", maps.site_rasters_json, name="site-rasters"),
    path("maps/sites/<int:site_id>/elevation.json", maps.elevation_json, name="elevation"),
    path("maps/scenarios/<int:scenario_id>/<slug:kind>.png", maps.raster_png, name="raster-png"),
    path("maps/scenarios/<int:scenario_id>/<slug:kind>.json", maps.raster_json, name="raster-json"),
    path(
        "maps/scenarios/<int:scenario_id>/<slug:kind>/value.json",
        maps.raster_value_json,
        name="raster-value",
    ),
]
