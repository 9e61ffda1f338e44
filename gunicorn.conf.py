"""gunicorn's configuration of RockRisk: `make demo`, `docker compose`, the load benchmark
(scripts/bench_load.py) and a production host (docs/deployment.md) start the same server.

    gunicorn -c gunicorn.conf.py [--bind 0.0.0.0:8000]

The environment sizes it: ROCKRISK_WEB_BIND (127.0.0.1:8000), ROCKRISK_WEB_WORKERS (2),
ROCKRISK_WEB_THREADS (4), ROCKRISK_WEB_TIMEOUT (120 s), ROCKRISK_WEB_ACCESS_LOG ("-": stdout;
empty: none). Every thread of every worker keeps one database connection while
DATABASE_CONN_MAX_AGE > 0: workers x threads of every web host, plus the Celery slots, must
stay below PostgreSQL's max_connections (docs/deployment.md).
"""

import os

wsgi_app = "rockrisk.wsgi:application"
bind = os.environ.get("ROCKRISK_WEB_BIND", "127.0.0.1:8000")
workers = int(os.environ.get("ROCKRISK_WEB_WORKERS", "2"))
# threads > 1: gunicorn's gthread workers; a request waiting on PostgreSQL leaves the others
threads = int(os.environ.get("ROCKRISK_WEB_THREADS", "4"))
# the estimate before an analysis runs a pilot simulation in the web process (seconds)
timeout = int(os.environ.get("ROCKRISK_WEB_TIMEOUT", "120"))
graceful_timeout = 30
# a worker is replaced after this many requests: memory held by GDAL and numpy returns
max_requests = 2000
max_requests_jitter = 200
accesslog = os.environ.get("ROCKRISK_WEB_ACCESS_LOG", "-") or None
# no preload: each worker opens GDAL and its database connections after the fork
preload_app = False
