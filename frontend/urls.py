from django.urls import path

from . import views

app_name = "frontend"

urlpatterns = [
    path("", views.site_list, name="site-list"),
]
