"""The settings a fresh process sees: run ``json.dumps(<expression>)`` in a new Python with
Django set up from ``env`` (the tests that check what the environment makes of the settings:
test_connections.py, test_xdist_isolation.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def settings_in_subprocess(expression: str, env: Mapping[str, str]):
    """The JSON value of ``expression`` (Python, with ``settings`` = django.conf.settings) in
    a new process started in the project's root with ``env``; fails the test naming stderr."""
    code = (
        "import json, django; from django.conf import settings; django.setup(); "
        f"print(json.dumps({expression}))"
    )
    result = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, env=dict(env), capture_output=True, text=True
    )
    assert result.returncode == 0, result.stderr
    return json.loads(result.stdout.strip().splitlines()[-1])
