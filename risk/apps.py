from django.apps import AppConfig


class RiskConfig(AppConfig):
    name = "risk"
    verbose_name = "Rockfall risk"
    default_auto_field = "django.db.models.BigAutoField"
