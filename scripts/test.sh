#!/usr/bin/env bash
# Run the whole suite against the real PostGIS, Redis, Celery worker processes and Chromium.
# Called by `make test` after scripts/setup.sh.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${VENV:-.venv}/bin/python
export DJANGO_SETTINGS_MODULE=rockrisk.settings.test
mkdir -p artifacts
echo "==> import contracts (lint-imports, .importlinter)"
"${VENV:-.venv}/bin/lint-imports" --no-cache
echo "==> migrations are up to date (makemigrations --check)"
"$PY" manage.py makemigrations --check --dry-run --settings=rockrisk.settings.test
echo "==> pytest"
exec "$PY" -m pytest -q "$@"
