"""What a Django process loads when it starts: every worker, web server and management command
pays for it (the tests start hundreds of them), and the simulator costs about 1.4 s to import
cold. Views, tasks and admin pages import it inside the functions that use it."""

import subprocess
import sys
from pathlib import Path


def test_django_setup_does_not_load_the_simulator():
    code = (
        "import sys, django\n"
        "django.setup()\n"
        "from django.urls import get_resolver\n"
        "get_resolver().url_patterns\n"
        "bad = sorted({m.split('.')[0] for m in sys.modules} & {'simulator'})\n"
        "assert not bad, bad\n"
    )
    root = Path(__file__).resolve().parents[1]
    env = {"DJANGO_SETTINGS_MODULE": "rockrisk.settings.test", "PATH": "/usr/bin:/bin"}
    subprocess.run([sys.executable, "-c", code], cwd=root, check=True, env=env)
