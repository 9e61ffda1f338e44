"""Page views: thin, they render templates; the data come from the REST API."""

from django.contrib.auth.decorators import login_required
from django.shortcuts import render


@login_required
def site_list(request):
    """The list of sites (the landing page after log-in)."""
    return render(request, "frontend/site_list.html")
