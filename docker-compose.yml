# Scale-out deployment: PostgreSQL, Redis, the web process (gunicorn) and Celery workers.
# `docker compose up --scale worker=4` runs four workers. Set SECRET_KEY and ALLOWED_HOSTS first.
x-app-env: &app-env
  SANE_PROFILE: production
  SECRET_KEY: ${SECRET_KEY:?set SECRET_KEY to a long random string}
  ALLOWED_HOSTS: ${ALLOWED_HOSTS:-localhost}
  SECURE_SSL_REDIRECT: ${SECURE_SSL_REDIRECT:-false}
  DATABASE_URL: postgres://sane:sane@postgres:5432/sane
  CELERY_BROKER_URL: redis://redis:6379/0
  REDIS_URL: redis://redis:6379/1
  MEDIA_ROOT: /data/media
  SANE_S3_BUCKET: ${SANE_S3_BUCKET:-}
  SANE_S3_ENDPOINT_URL: ${SANE_S3_ENDPOINT_URL:-}
  AWS_ACCESS_KEY_ID: ${AWS_ACCESS_KEY_ID:-}
  AWS_SECRET_ACCESS_KEY: ${AWS_SECRET_ACCESS_KEY:-}

services:
  postgres:
    image: postgres:15
    environment:
      POSTGRES_USER: sane
      POSTGRES_PASSWORD: sane
      POSTGRES_DB: sane
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U sane -d sane"]
      interval: 5s
      timeout: 3s
      retries: 20

  redis:
    image: redis:7
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redisdata:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20

  web:
    build: .
    command: >
      sh -c "python manage.py migrate --noinput &&
             gunicorn sane_platform.wsgi:application --bind 0.0.0.0:8000 --workers 3 --timeout 60"
    environment: *app-env
    ports:
      - "8000:8000"
    volumes:
      - media:/data/media
    depends_on:
      postgres: { condition: service_healthy }
      redis: { condition: service_healthy }
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 10

  worker:
    build: .
    command: celery -A sane_platform worker --loglevel=INFO --concurrency=2
    environment: *app-env
    volumes:
      - media:/data/media
    depends_on:
      postgres: { condition: service_healthy }
      redis: { condition: service_healthy }
    healthcheck:
      test: ["CMD-SHELL", "celery -A sane_platform inspect ping -d celery@$$HOSTNAME --timeout 5"]
      interval: 30s
      timeout: 10s
      retries: 5

  beat:
    build: .
    command: celery -A sane_platform beat --loglevel=INFO
    environment: *app-env
    depends_on:
      redis: { condition: service_healthy }

volumes:
  pgdata:
  redisdata:
  media:
