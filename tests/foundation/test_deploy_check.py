"""``manage.py check --deploy`` with production settings reports no warnings."""

import os
import secrets
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def _check(env_overrides):
    # a production environment: none of the test run's DJANGO_* switches (settings module,
    # DJANGO_ALLOW_ASYNC_UNSAFE that the browser tests set)
    env = {k: v for k, v in os.environ.items() if not k.startswith("DJANGO_")}
    env.update(env_overrides)
    return subprocess.run(
        [
            sys.executable,
            "manage.py",
            "check",
            "--deploy",
            "--fail-level",
            "WARNING",
            "--settings=rockrisk.settings.production",
        ],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )


def test_production_settings_pass_the_deploy_check():
    result = _check(
        {
            "DEBUG": "0",
            "SECRET_KEY": secrets.token_urlsafe(64),
            "ALLOWED_HOSTS": "rockrisk.example.org",
        }
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "System check identified no issues" in result.stdout
    assert "WARNINGS" not in result.stdout + result.stderr


def test_production_refuses_to_start_without_a_secret_key():
    result = _check({"DEBUG": "0", "SECRET_KEY": "", "ALLOWED_HOSTS": "rockrisk.example.org"})
    assert result.returncode != 0
    assert "SECRET_KEY must be set" in result.stderr
