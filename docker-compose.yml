# RockRisk with Docker: `docker compose up --build`, then http://127.0.0.1:8000
# The same environment variables as rockrisk/settings/base.py reads.
x-app-env: &app-env
  DJANGO_SETTINGS_MODULE: rockrisk.settings.local
  DATABASE_URL: postgis://rockrisk:rockrisk@db:5432/rockrisk
  CELERY_BROKER_URL: redis://redis:6379/0
  CELERY_RESULT_BACKEND: redis://redis:6379/0
  REDIS_URL: redis://redis:6379/0
  SECRET_KEY: ${SECRET_KEY:-insecure-compose-key-change-me}
  DEBUG: ${DEBUG:-1}
  ALLOWED_HOSTS: ${ALLOWED_HOSTS:-127.0.0.1,localhost,web}
  MEDIA_ROOT: /data/media
  STATIC_ROOT: /data/static

services:
  db:
    image: postgis/postgis:15-3.4
    environment:
      POSTGRES_USER: rockrisk
      POSTGRES_PASSWORD: rockrisk
      POSTGRES_DB: rockrisk
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U rockrisk -d rockrisk"]
      interval: 5s
      retries: 20

  redis:
    image: redis:7
    command: ["redis-server", "--save", "", "--appendonly", "no"]
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      retries: 20

  web:
    build: .
    command: >
      sh -c "python manage.py migrate --noinput && python manage.py collectstatic --noinput &&
             gunicorn rockrisk.wsgi -c gunicorn.conf.py --bind 0.0.0.0:8000"
    environment:
      <<: *app-env
      # gunicorn.conf.py: 2 workers x 4 threads, each keeping its connection (docs/deployment.md)
      DATABASE_CONN_MAX_AGE: "60"
    ports:
      - "8000:8000"
    volumes:
      - media:/data
    depends_on:
      db: {condition: service_healthy}
      redis: {condition: service_healthy}

  worker:
    build: .
    command: celery -A rockrisk worker -l info --concurrency 2
    environment: *app-env
    volumes:
      - media:/data
    depends_on:
      db: {condition: service_healthy}
      redis: {condition: service_healthy}

  beat:
    build: .
    command: celery -A rockrisk beat -l info --scheduler django_celery_beat.schedulers:DatabaseScheduler
    environment: *app-env
    depends_on:
      db: {condition: service_healthy}
      redis: {condition: service_healthy}

volumes:
  pgdata:
  media:
