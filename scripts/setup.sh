#!/usr/bin/env bash
# Set up everything RockRisk needs on a Debian/Ubuntu machine, idempotently:
#   system packages (PostGIS matching the running PostgreSQL, GDAL/GEOS/PROJ, Redis, Chromium,
#   Node.js), running services, the database with PostGIS, the Python venv with the compiled
#   simulator, and the front end's npm packages.
# A second run changes nothing. A failing step says which step and what to do.
# Usage: scripts/setup.sh [--no-browser]
set -euo pipefail

cd "$(dirname "$0")/.."
ROOT=$(pwd)
VENV=${VENV:-$ROOT/.venv}
PYTHON=${PYTHON:-python3}
DB_NAME=${ROCKRISK_DB_NAME:-rockrisk}
WITH_BROWSER=1
[ "${1:-}" = "--no-browser" ] && WITH_BROWSER=0

SUDO=""
if [ "$(id -u)" != 0 ]; then SUDO="sudo"; fi

step() { CURRENT_STEP="$1"; echo "==> $1"; }
fail() {
  echo "!! setup failed at step: ${CURRENT_STEP:-?}" >&2
  echo "!! $1" >&2
  exit 1
}
trap 'fail "command failed (line $LINENO). Fix the cause above and run scripts/setup.sh again; finished steps are skipped."' ERR

have_pkg() { dpkg-query -W -f='${Status}' "$1" 2>/dev/null | grep -q "install ok installed"; }

APT_UPDATED=0
apt_install() {
  local missing=()
  for pkg in "$@"; do have_pkg "$pkg" || missing+=("$pkg"); done
  [ ${#missing[@]} -eq 0 ] && return 0
  command -v apt-get >/dev/null || fail "apt-get not found: install ${missing[*]} by hand"
  if [ $APT_UPDATED = 0 ]; then $SUDO apt-get update -qq; APT_UPDATED=1; fi
  echo "    installing: ${missing[*]}"
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
}

pg_is_up() { pg_isready -h 127.0.0.1 -p 5432 -q 2>/dev/null; }
redis_is_up() { (exec 3<>/dev/tcp/127.0.0.1/6379 && printf 'PING\r\n' >&3 && head -c 5 <&3 | grep -q PONG) 2>/dev/null; }

step "PostgreSQL server"
if ! command -v pg_isready >/dev/null && ! ls /usr/lib/postgresql/*/bin/postgres >/dev/null 2>&1; then
  apt_install postgresql postgresql-client
fi
PG_MAJOR=$(ls /usr/lib/postgresql 2>/dev/null | sort -n | tail -n 1)
[ -n "$PG_MAJOR" ] || fail "no PostgreSQL server found under /usr/lib/postgresql"
echo "    PostgreSQL $PG_MAJOR"

step "PostGIS for PostgreSQL $PG_MAJOR, GDAL, GEOS, PROJ"
GDAL_PKG=$(apt-cache show libgdal32 >/dev/null 2>&1 && echo libgdal32 || echo libgdal-dev)
apt_install "postgresql-$PG_MAJOR-postgis-3" gdal-bin "$GDAL_PKG" libgeos-c1v5 binutils

step "Pango, HarfBuzz and fonts (WeasyPrint renders the analysis report's PDF)"
apt_install libpango-1.0-0 libpangoft2-1.0-0 libharfbuzz-subset0 fonts-dejavu-core

step "Redis server"
command -v redis-server >/dev/null || apt_install redis-server

step "Node.js and npm (front-end packages)"
command -v npm >/dev/null || apt_install nodejs npm

if [ $WITH_BROWSER = 1 ]; then
  step "Chromium (browser tests)"
  command -v chromium >/dev/null || apt_install chromium
fi

step "Start PostgreSQL"
if ! pg_is_up; then
  CLUSTER=$(ls /etc/postgresql/"$PG_MAJOR" 2>/dev/null | head -n 1)
  [ -n "$CLUSTER" ] || { $SUDO pg_createcluster "$PG_MAJOR" main; CLUSTER=main; }
  $SUDO pg_ctlcluster --skip-systemctl-redirect "$PG_MAJOR" "$CLUSTER" start || true
  for _ in $(seq 1 30); do pg_is_up && break; sleep 1; done
  pg_is_up || fail "PostgreSQL does not answer on 127.0.0.1:5432: see /var/log/postgresql/"
fi

step "Start Redis"
if ! redis_is_up; then
  mkdir -p /var/lib/redis /var/log/redis 2>/dev/null || true
  redis-server --daemonize yes --bind 127.0.0.1 --port 6379 --save "" --appendonly no \
    --dir /var/lib/redis --logfile /var/log/redis/rockrisk.log
  for _ in $(seq 1 20); do redis_is_up && break; sleep 0.5; done
  redis_is_up || fail "Redis does not answer on 127.0.0.1:6379: see /var/log/redis/rockrisk.log"
fi

step "Database $DB_NAME with PostGIS"
PSQL="psql -h 127.0.0.1 -U postgres -v ON_ERROR_STOP=1 -qtA"
if ! $PSQL -d postgres -c "SELECT 1" >/dev/null 2>&1; then
  # Trust auth over TCP is the default of this machine kind; elsewhere, use the local socket.
  PSQL="$SUDO -u postgres psql -v ON_ERROR_STOP=1 -qtA"
  $SUDO -u postgres psql -c "ALTER USER postgres PASSWORD 'postgres'" >/dev/null \
    || fail "cannot reach PostgreSQL as user postgres"
fi
if [ "$($PSQL -d postgres -c "SELECT 1 FROM pg_database WHERE datname='$DB_NAME'")" != 1 ]; then
  $PSQL -d postgres -c "CREATE DATABASE $DB_NAME"
fi
$PSQL -d "$DB_NAME" -c "CREATE EXTENSION IF NOT EXISTS postgis" >/dev/null
echo "    $($PSQL -d "$DB_NAME" -c 'SELECT postgis_full_version()' | cut -c1-60)..."

step "Python virtual environment ($VENV)"
if [ ! -x "$VENV/bin/python" ]; then
  "$PYTHON" -m venv "$VENV" || { apt_install python3-venv python3-dev; "$PYTHON" -m venv "$VENV"; }
fi
"$VENV/bin/python" -m pip install -q --upgrade pip wheel "setuptools>=77" "Cython>=3,<4" "numpy>=1.26,<3"

step "Install RockRisk and compile the simulator (pip install -e .)"
"$VENV/bin/python" -m pip install -q --no-build-isolation -e ".[dev]"
"$VENV/bin/python" -c "import simulator._trajectory; print('    simulator kernel built')"

step "Front-end packages (npm ci)"
if [ -f frontend/package.json ]; then
  (cd frontend && if [ -f package-lock.json ]; then npm ci --no-audit --no-fund --silent; else npm install --no-audit --no-fund --silent; fi)
  (cd frontend && npm run --silent build)
fi

trap - ERR
echo "==> setup complete"
