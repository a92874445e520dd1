# The whole deployment: PostgreSQL, Redis, MinIO (S3-compatible object storage, its bucket created at
# start), the web process (gunicorn), Celery workers and one Celery beat. Every service has a healthcheck.
#   SECRET_KEY=$(python3 -c 'import secrets; print(secrets.token_urlsafe(50))') docker compose up
#   docker compose up --scale worker=4        # four workers
# Before exposing it: set ALLOWED_HOSTS (and SANE_SITE_URL, CSRF_TRUSTED_ORIGINS) to the public host,
# and AWS_ACCESS_KEY_ID / AWS_SECRET_ACCESS_KEY (also MinIO's root credentials here) to your own.
# tests/platform/test_compose_file.py checks this file against README's configuration table.

# One environment for web, worker and beat: README's configuration table, with its defaults, except
# where a deployment on these services needs another (the services' URLs, production, MinIO).
x-environment: &env
  SANE_PROFILE: ${SANE_PROFILE:-production}
  SECRET_KEY: ${SECRET_KEY:?set SECRET_KEY to a random string of at least 50 characters}
  DEBUG: ${DEBUG:-false}
  # the names browsers use (here: this machine's); web's healthcheck sends the first one as its Host,
  # so it passes whatever is set
  ALLOWED_HOSTS: ${ALLOWED_HOSTS:-localhost,127.0.0.1}
  CSRF_TRUSTED_ORIGINS: ${CSRF_TRUSTED_ORIGINS:-}
  SANE_SITE_URL: ${SANE_SITE_URL:-http://127.0.0.1:8000}
  # the services of this file (fixed: they are wired to the containers and volumes below)
  DATABASE_URL: postgres://sane:sane@postgres:5432/sane
  DATABASE_CONN_MAX_AGE: ${DATABASE_CONN_MAX_AGE:-60}
  CELERY_BROKER_URL: redis://redis:6379/0
  REDIS_URL: redis://redis:6379/1
  CELERY_RESULT_BACKEND: redis://redis:6379/1
  CELERY_VISIBILITY_TIMEOUT: ${CELERY_VISIBILITY_TIMEOUT:-240}
  CELERY_RESULT_EXPIRES: ${CELERY_RESULT_EXPIRES:-604800}
  MEDIA_ROOT: /data/media  # the media volume
  # the bucket of the minio service below (createbuckets makes it); point these at AWS or another store
  # to use that instead. Signed media URLs name SANE_S3_ENDPOINT_URL's host: browsers must reach it too
  SANE_S3_BUCKET: ${SANE_S3_BUCKET:-sane}
  SANE_S3_ENDPOINT_URL: ${SANE_S3_ENDPOINT_URL:-http://minio:9000}
  SANE_S3_REGION: ${SANE_S3_REGION:-us-east-1}
  SANE_S3_PREFIX: ${SANE_S3_PREFIX:-}
  SANE_SIGNED_URL_SECONDS: ${SANE_SIGNED_URL_SECONDS:-300}
  AWS_ACCESS_KEY_ID: ${AWS_ACCESS_KEY_ID:-sane-minio}
  AWS_SECRET_ACCESS_KEY: ${AWS_SECRET_ACCESS_KEY:-change-me-minio-secret}
  # plain HTTP on port 8000 here; behind a TLS proxy that does not redirect, set it to true
  SECURE_SSL_REDIRECT: ${SECURE_SSL_REDIRECT:-false}
  SECURE_HSTS_SECONDS: ${SECURE_HSTS_SECONDS:-31536000}
  SANE_PROPOSAL_SCORER: ${SANE_PROPOSAL_SCORER:-ce}
  SANE_PROPOSAL_MIN_SCORE: ${SANE_PROPOSAL_MIN_SCORE:-0.5}
  SANE_CONTEXT_CACHE_FRAMES: ${SANE_CONTEXT_CACHE_FRAMES:-8}
  SANE_CONTEXT_CACHE_MB: ${SANE_CONTEXT_CACHE_MB:-512}
  SANE_MAX_POINTS_PER_FRAME: ${SANE_MAX_POINTS_PER_FRAME:-2000000}
  SANE_MAX_POINT_FILE_BYTES: ${SANE_MAX_POINT_FILE_BYTES:-209715200}
  MTURK_SANDBOX: ${MTURK_SANDBOX:-true}
  MTURK_ENDPOINT_URL: ${MTURK_ENDPOINT_URL:-}
  MTURK_REGION: ${MTURK_REGION:-us-east-1}
  # set these for MTurk: left empty, the AWS_* keys above (MinIO's) would be tried
  MTURK_AWS_ACCESS_KEY_ID: ${MTURK_AWS_ACCESS_KEY_ID:-}
  MTURK_AWS_SECRET_ACCESS_KEY: ${MTURK_AWS_SECRET_ACCESS_KEY:-}
  MTURK_SERVICE_FAULT_RETRIES: ${MTURK_SERVICE_FAULT_RETRIES:-3}
  MTURK_RETRY_BACKOFF_S: ${MTURK_RETRY_BACKOFF_S:-1.0}
  MTURK_WORKER_ORIGINS: ${MTURK_WORKER_ORIGINS:-https://www.mturk.com,https://worker.mturk.com,https://workersandbox.mturk.com}
  MTURK_SUBMIT_ORIGINS: ${MTURK_SUBMIT_ORIGINS:-https://www.mturk.com,https://workersandbox.mturk.com}
  # Prolific (workers/backends/prolific.py): set the token to publish there; the hook secret to receive its webhooks
  PROLIFIC_TOKEN: ${PROLIFIC_TOKEN:-}
  PROLIFIC_API_URL: ${PROLIFIC_API_URL:-https://api.prolific.com/api/v1}
  PROLIFIC_COMPLETION_URL: ${PROLIFIC_COMPLETION_URL:-https://app.prolific.com/submissions/complete?cc={code}}
  PROLIFIC_WEBHOOK_SECRET: ${PROLIFIC_WEBHOOK_SECRET:-}
  PROLIFIC_ALLOW_HTTP: ${PROLIFIC_ALLOW_HTTP:-false}
  PROLIFIC_TIMEOUT_S: ${PROLIFIC_TIMEOUT_S:-20}
  PROLIFIC_RETRIES: ${PROLIFIC_RETRIES:-2}
  PROLIFIC_MAX_RETRY_WAIT_S: ${PROLIFIC_MAX_RETRY_WAIT_S:-10}
  CROWD_LINK_MAX_AGE_S: ${CROWD_LINK_MAX_AGE_S:-2592000}
  CROWD_BUILTIN_FEE_RATE: ${CROWD_BUILTIN_FEE_RATE:-0.0}
  LOG_LEVEL: ${LOG_LEVEL:-INFO}
  SANE_RATE_ONECLICK: ${SANE_RATE_ONECLICK:-120/min}
  SANE_RATE_TRACK: ${SANE_RATE_TRACK:-60/min}
  SANE_RATE_SYNC: ${SANE_RATE_SYNC:-360/min}
  SANE_RATE_CARRY: ${SANE_RATE_CARRY:-20/min}
  SANE_TRACK_MAX_BOXES: ${SANE_TRACK_MAX_BOXES:-200}
  SANE_TRACK_MAX_OBSTACLES: ${SANE_TRACK_MAX_OBSTACLES:-200}
  SANE_CARRY_MAX_STEPS: ${SANE_CARRY_MAX_STEPS:-1000}
  SANE_CARRY_MAX_SECONDS: ${SANE_CARRY_MAX_SECONDS:-4}
  SANE_TRACK_SIZE_MAX_BOXES: ${SANE_TRACK_SIZE_MAX_BOXES:-100}

# what web, worker and beat wait for: the database, the broker and the bucket
x-app-depends-on: &app-depends-on
  postgres: { condition: service_healthy }
  redis: { condition: service_healthy }
  createbuckets: { condition: service_completed_successfully }

services:
  postgres:
    image: postgres:15.8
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
    image: redis:7.4
    command: ["redis-server", "--appendonly", "yes"]
    volumes:
      - redisdata:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 20

  # S3-compatible object storage for the media (point clouds, payloads, images). MinIO's images come from
  # quay.io: Docker Hub removed minio/minio and minio/mc in September 2026 (the same pinned tags remain on
  # quay.io; the community edition is archived, so this is a frozen release). Its S3 API is published
  # on 127.0.0.1:9000 only: signed media URLs send browsers there (see SANE_S3_ENDPOINT_URL).
  minio:
    image: quay.io/minio/minio:RELEASE.2025-09-07T16-13-09Z
    command: ["server", "/data", "--console-address", ":9001"]
    environment:
      MINIO_ROOT_USER: ${AWS_ACCESS_KEY_ID:-sane-minio}
      MINIO_ROOT_PASSWORD: ${AWS_SECRET_ACCESS_KEY:-change-me-minio-secret}
    ports:
      - "127.0.0.1:9000:9000"
    volumes:
      - miniodata:/data
    healthcheck:
      # the image has no curl: mc (shipped in it) asks /minio/health/ready of the local server
      test: ["CMD", "mc", "ready", "local"]
      interval: 5s
      timeout: 5s
      retries: 20

  # one-shot: creates the bucket (private: no anonymous access) and exits; web, worker and beat wait for it
  createbuckets:
    image: quay.io/minio/mc:RELEASE.2025-08-13T08-35-41Z
    depends_on:
      minio: { condition: service_healthy }
    environment:
      MINIO_ROOT_USER: ${AWS_ACCESS_KEY_ID:-sane-minio}
      MINIO_ROOT_PASSWORD: ${AWS_SECRET_ACCESS_KEY:-change-me-minio-secret}
      SANE_S3_BUCKET: ${SANE_S3_BUCKET:-sane}
    entrypoint:
      - /bin/sh
      - -c
      - >-
        mc alias set sane http://minio:9000 "$$MINIO_ROOT_USER" "$$MINIO_ROOT_PASSWORD" &&
        mc mb --ignore-existing "sane/$$SANE_S3_BUCKET" &&
        mc anonymous set none "sane/$$SANE_S3_BUCKET"
    restart: "no"

  web:
    build: .
    command: >
      sh -c "python manage.py migrate --noinput &&
             gunicorn sane_platform.wsgi:application --bind 0.0.0.0:8000 --workers 3 --timeout 60"
    environment: *env
    ports:
      - "8000:8000"
    volumes:
      - media:/data/media
    depends_on: *app-depends-on
    healthcheck:
      # Host: the first name of ALLOWED_HOSTS (a wildcard gives localhost), so Django accepts it whatever
      # ALLOWED_HOSTS is; X-Forwarded-Proto: https, so SECURE_SSL_REDIRECT=true does not redirect it
      test:
        - CMD
        - python
        - -c
        - >-
          import os, urllib.request as r;
          names = [h.strip().lstrip('.') for h in os.environ.get('ALLOWED_HOSTS', '').split(',')];
          host = next((h for h in names if h and '*' not in h), 'localhost');
          r.urlopen(r.Request('http://127.0.0.1:8000/healthz',
          headers={'Host': host, 'X-Forwarded-Proto': 'https'}), timeout=5)
      interval: 10s
      timeout: 8s
      retries: 10
      start_period: 60s

  worker:
    build: .
    command: celery -A sane_platform worker --loglevel=INFO --concurrency=2
    environment: *env
    volumes:
      - media:/data/media
    depends_on: *app-depends-on
    healthcheck:
      test: ["CMD-SHELL", "celery -A sane_platform inspect ping -d celery@$$HOSTNAME --timeout 5"]
      interval: 30s
      timeout: 20s
      retries: 5
      start_period: 60s

  # one beat per deployment (never scale it). --enable-remote-control: beat answers `inspect ping` as
  # celerybeat@HOSTNAME while its scheduler keeps ticking, and stops answering when it stalls
  beat:
    build: .
    command: >
      celery -A sane_platform beat --loglevel=INFO --schedule /tmp/celerybeat-schedule
      --enable-remote-control
    environment: *env
    depends_on: *app-depends-on
    healthcheck:
      test: ["CMD-SHELL", "celery -A sane_platform inspect ping -d celerybeat@$$HOSTNAME --timeout 5"]
      interval: 30s
      timeout: 20s
      retries: 5
      start_period: 60s

volumes:
  pgdata:
  redisdata:
  miniodata:
  media:
