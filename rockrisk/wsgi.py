"""WSGI entry point (gunicorn rockrisk.wsgi)."""

import os

from django.core.wsgi import get_wsgi_application

os.environ.setdefault("DJANGO_SETTINGS_MODULE", "rockrisk.settings.local")

application = get_wsgi_application()
