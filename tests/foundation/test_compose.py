"""docker-compose.yml agrees with the settings: services, and the variables they read."""

import re
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
SETTINGS_DIR = ROOT / "rockrisk" / "settings"


def _settings_variables() -> set[str]:
    """Every environment variable name the settings read (env_* calls and os.environ)."""
    names: set[str] = set()
    pattern = re.compile(
        r"(?:env_str|env_bool|env_int|env_list)\(\s*\"([A-Z_]+)\"|environ(?:\.get)?\(\s*\"([A-Z_]+)\""
    )
    for path in SETTINGS_DIR.glob("*.py"):
        for match in pattern.finditer(path.read_text()):
            names.add(match.group(1) or match.group(2))
    return names


def test_compose_has_the_services_of_the_design():
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    assert {"db", "redis", "web", "worker", "beat"} <= set(compose["services"])
    assert "postgis" in compose["services"]["db"]["image"]
    assert "gunicorn" in compose["services"]["web"]["command"]
    assert "celery -A rockrisk worker" in compose["services"]["worker"]["command"]
    assert "DatabaseScheduler" in compose["services"]["beat"]["command"]


def test_compose_variables_are_the_ones_the_settings_read():
    compose = yaml.safe_load((ROOT / "docker-compose.yml").read_text())
    read = _settings_variables()
    assert {
        "DATABASE_URL",
        "CELERY_BROKER_URL",
        "REDIS_URL",
        "SECRET_KEY",
        "DEBUG",
        "ALLOWED_HOSTS",
        "MEDIA_ROOT",
    } <= read
    for name in ("web", "worker", "beat"):
        env = compose["services"][name]["environment"]
        unknown = set(env) - read - {"DJANGO_SETTINGS_MODULE"}
        assert not unknown, f"{name} sets variables no setting reads: {unknown}"
        for required in ("DATABASE_URL", "CELERY_BROKER_URL", "SECRET_KEY"):
            assert required in env, f"{name} lacks {required}"
    db = compose["services"]["db"]["environment"]
    url = compose["services"]["web"]["environment"]["DATABASE_URL"]
    assert url.startswith("postgis://")
    assert f"{db['POSTGRES_USER']}:{db['POSTGRES_PASSWORD']}@db:5432/{db['POSTGRES_DB']}" in url
