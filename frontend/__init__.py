"""The browser front end: Django templates and static files for the Leaflet risk map.

What belongs here: the pages (site list, site map), their small plain JavaScript, and the
views that render them; Leaflet and the chart library are installed from npm and served by the
app (never from a CDN).
"""
