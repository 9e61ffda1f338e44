"""The RockRisk Django project: settings, URLs, the WSGI entry point and the Celery app.

The Celery app is imported here so that ``@shared_task`` binds to it when Django starts.
"""

from .celery import app as celery_app

__all__ = ["celery_app"]
