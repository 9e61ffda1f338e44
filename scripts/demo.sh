#!/usr/bin/env bash
# `make demo`: migrate, create the admin, load the synthetic demo site, start two Celery
# workers and beat, analyse the site through them, then serve http://127.0.0.1:8000 with
# gunicorn (gunicorn.conf.py: the production server, static files by whitenoise).
# `scripts/demo.sh --stop` stops the background processes it started.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${VENV:-.venv}/bin/python
export DJANGO_SETTINGS_MODULE=${DJANGO_SETTINGS_MODULE:-rockrisk.settings.local}
RUN=var/run
LOG=var/log
mkdir -p "$RUN" "$LOG"
WORKERS=${ROCKRISK_DEMO_WORKERS:-2}
# gunicorn's workers live long: each thread keeps its connection (2 x 4 here, docs/deployment.md)
export DATABASE_CONN_MAX_AGE=${DATABASE_CONN_MAX_AGE:-60}

stop_all() {
  for pidfile in "$RUN"/*.pid; do
    [ -e "$pidfile" ] || continue
    pid=$(cat "$pidfile")
    if kill -0 "$pid" 2>/dev/null; then kill -TERM -- "-$pid" 2>/dev/null || kill -TERM "$pid" || true; fi
    rm -f "$pidfile"
  done
}

if [ "${1:-}" = "--stop" ]; then stop_all; echo "demo processes stopped"; exit 0; fi

stop_all  # a previous demo's processes

echo "==> migrate"
"$PY" manage.py migrate --noinput
echo "==> static files"
"$PY" manage.py collectstatic --noinput >/dev/null

echo "==> admin user"
"$PY" manage.py demo_admin

echo "==> demo site (synthetic terrain)"
"$PY" manage.py demo_site

echo "==> Celery: $WORKERS worker process(es) and beat"
for i in $(seq 1 "$WORKERS"); do
  setsid "$PY" -m celery -A rockrisk worker --concurrency=1 -n "demo$i@%h" -l info \
    >"$LOG/worker$i.log" 2>&1 &
  echo $! >"$RUN/worker$i.pid"
done
setsid "$PY" -m celery -A rockrisk beat -l info --pidfile= \
  --scheduler django_celery_beat.schedulers:DatabaseScheduler >"$LOG/beat.log" 2>&1 &
echo $! >"$RUN/beat.pid"

echo "==> analyse the demo site (every volume class x fragmentation on/off x fences on/off)"
"$PY" manage.py analyse_site --site demo --wait

SITE_ID=$("$PY" manage.py shell -v 0 -c "from risk.models import Site; print(Site.objects.get(slug='demo').pk)")
echo
echo "==> RockRisk is running at http://127.0.0.1:8000/"
echo "    the demo site's risk map: http://127.0.0.1:8000/sites/$SITE_ID/  (log in as admin)"
echo "    admin: http://127.0.0.1:8000/admin/   API: http://127.0.0.1:8000/api/docs/"
echo "    workers and beat keep running in the background; 'make stop' ends them."
echo "==> gunicorn (gunicorn.conf.py; Ctrl-C or make stop ends it)"
exec "$PY" -m gunicorn rockrisk.wsgi -c gunicorn.conf.py --bind 127.0.0.1:8000 --pid "$RUN/gunicorn.pid"
