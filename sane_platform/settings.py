"""Settings, every one from the environment with a safe default (README lists them all).

Two profiles: ``development`` (the default: SQLite, eager jobs, local media, DEBUG on) and
``production`` (SANE_PROFILE=production), which refuses to start on the insecure defaults.
"""

from __future__ import annotations

import os
from pathlib import Path

import dj_database_url
from django.core.exceptions import ImproperlyConfigured

BASE_DIR = Path(__file__).resolve().parent.parent
VAR_DIR = Path(os.environ.get("SANE_VAR_DIR", BASE_DIR / "var"))

_TRUE = {"1", "true", "yes", "on"}
_FALSE = {"0", "false", "no", "off", ""}


def env_bool(name: str, default: bool) -> bool:
    raw = os.environ.get(name)
    if raw is None:
        return default
    value = raw.strip().lower()
    if value in _TRUE:
        return True
    if value in _FALSE:
        return False
    raise ImproperlyConfigured(f"{name}={raw!r} is not a boolean (use true/false)")


def env_list(name: str, default: list[str]) -> list[str]:
    raw = os.environ.get(name)
    if raw is None:
        return default
    return [item.strip() for item in raw.split(",") if item.strip()]


PROFILE = os.environ.get("SANE_PROFILE", "development").strip().lower()
if PROFILE not in ("development", "production"):
    raise ImproperlyConfigured(f"SANE_PROFILE must be development or production, not {PROFILE!r}")
PRODUCTION = PROFILE == "production"

_INSECURE_KEY = "django-insecure-sane-development-key-never-use-in-production"
SECRET_KEY = os.environ.get("SECRET_KEY", _INSECURE_KEY)
DEBUG = env_bool("DEBUG", not PRODUCTION)

if PRODUCTION:
    problems = []
    if SECRET_KEY == _INSECURE_KEY or SECRET_KEY.startswith("django-insecure") or len(SECRET_KEY) < 50:
        problems.append("SECRET_KEY must be set to a random string of at least 50 characters")
    if DEBUG:
        problems.append("DEBUG must be false")
    if not os.environ.get("ALLOWED_HOSTS"):
        problems.append("ALLOWED_HOSTS must name the public host(s)")
    if problems:
        raise ImproperlyConfigured("production profile refuses insecure settings: " + "; ".join(problems))

ALLOWED_HOSTS = env_list("ALLOWED_HOSTS", ["localhost", "127.0.0.1", "[::1]", "testserver"])
CSRF_TRUSTED_ORIGINS = env_list("CSRF_TRUSTED_ORIGINS", [])
SITE_URL = os.environ.get("SANE_SITE_URL", "http://127.0.0.1:8000").rstrip("/")

INSTALLED_APPS = [
    "django.contrib.admin",
    "django.contrib.auth",
    "django.contrib.contenttypes",
    "django.contrib.sessions",
    "django.contrib.messages",
    "django.contrib.staticfiles",
    "rest_framework",
    "drf_spectacular",
    "drf_spectacular_sidecar",  # Swagger UI and Redoc served from /static/, pinned in pyproject (no CDN)
    "django_celery_results",
    "tasks",
    "workers",
]

MIDDLEWARE = [
    "sane_platform.server_timing.ServerTimingMiddleware",  # first: times all of the rest
    "django.middleware.security.SecurityMiddleware",
    "django.contrib.sessions.middleware.SessionMiddleware",
    "django.middleware.common.CommonMiddleware",
    "django.middleware.csrf.CsrfViewMiddleware",
    "django.contrib.auth.middleware.AuthenticationMiddleware",
    "django.contrib.messages.middleware.MessageMiddleware",
    "django.middleware.clickjacking.XFrameOptionsMiddleware",
    "tasks.api.errors.JSONErrorMiddleware",  # /api/ errors as JSON, never Django's HTML pages
]

if PRODUCTION:  # whitenoise serves collected static files; runserver serves them in development
    MIDDLEWARE.insert(MIDDLEWARE.index("django.middleware.security.SecurityMiddleware") + 1,
                      "whitenoise.middleware.WhiteNoiseMiddleware")

ROOT_URLCONF = "sane_platform.urls"
WSGI_APPLICATION = "sane_platform.wsgi.application"

TEMPLATES = [
    {
        "BACKEND": "django.template.backends.django.DjangoTemplates",
        "DIRS": [BASE_DIR / "templates"],
        "APP_DIRS": True,
        "OPTIONS": {
            "context_processors": [
                "django.template.context_processors.request",
                "django.contrib.auth.context_processors.auth",
                "django.contrib.messages.context_processors.messages",
            ],
        },
    },
]

# --- database ---------------------------------------------------------------------------------
DATABASES = {
    "default": dj_database_url.parse(
        os.environ.get("DATABASE_URL", f"sqlite:///{VAR_DIR / 'db.sqlite3'}"),
        conn_max_age=int(os.environ.get("DATABASE_CONN_MAX_AGE", "60")),
        conn_health_checks=True,
    )
}
if DATABASES["default"]["ENGINE"] == "django.db.backends.sqlite3":
    Path(DATABASES["default"]["NAME"]).parent.mkdir(parents=True, exist_ok=True)
    DATABASES["default"]["CONN_MAX_AGE"] = 0
    # IMMEDIATE transactions take the write lock up front, so concurrent requests wait for each
    # other instead of failing with "database is locked" when a reader upgrades to a writer
    DATABASES["default"].setdefault("OPTIONS", {}).update({"timeout": 20, "transaction_mode": "IMMEDIATE"})
    # a file, not memory, so a Celery worker process started by the tests sees the test database
    DATABASES["default"]["TEST"] = {"NAME": str(VAR_DIR / "test-db.sqlite3")}
DEFAULT_AUTO_FIELD = "django.db.models.BigAutoField"

AUTH_PASSWORD_VALIDATORS = [
    {"NAME": "django.contrib.auth.password_validation.UserAttributeSimilarityValidator"},
    {"NAME": "django.contrib.auth.password_validation.MinimumLengthValidator"},
    {"NAME": "django.contrib.auth.password_validation.CommonPasswordValidator"},
    {"NAME": "django.contrib.auth.password_validation.NumericPasswordValidator"},
]

LANGUAGE_CODE = "en-us"
TIME_ZONE = "UTC"
USE_I18N = True
USE_TZ = True

# --- static files and storage -----------------------------------------------------------------
# three.js comes from npm (node_modules); staticfiles serves it under /static/vendor/three/.
STATIC_URL = "static/"
STATIC_ROOT = Path(os.environ.get("STATIC_ROOT", BASE_DIR / "staticfiles"))
NODE_MODULES = Path(os.environ.get("SANE_NODE_MODULES", BASE_DIR / "node_modules"))
STATICFILES_DIRS = [
    BASE_DIR / "static",
    ("vendor/three/build", NODE_MODULES / "three" / "build"),
    ("vendor/three/addons", NODE_MODULES / "three" / "examples" / "jsm"),
]
# Static files go out gzip-compressed in every profile (three.js: 2.1 MB as npm ships it, ~430 kB so):
# in production WhiteNoise serves collectstatic's gzip copies (STORAGES below, whatever the profile
# collectstatic ran under); runserver and the tests' live server run no middleware for static files,
# so there the first finder answers a text file with a gzip copy (sane_platform/devstatic.py).
if not PRODUCTION:
    STATICFILES_FINDERS = ["sane_platform.devstatic.GzipFinder",
                           "django.contrib.staticfiles.finders.FileSystemFinder",
                           "django.contrib.staticfiles.finders.AppDirectoriesFinder"]
MEDIA_URL = "media/"
MEDIA_ROOT = Path(os.environ.get("MEDIA_ROOT", VAR_DIR / "media"))

S3_BUCKET = os.environ.get("SANE_S3_BUCKET", "")
# With S3 the points, payload and image endpoints answer (after their access check) with a URL of the
# bucket signed for this many seconds (tasks/actions/media_urls.py); answers that carry one are cached
# for at most this less 30 s.
SANE_SIGNED_URL_SECONDS = int(os.environ.get("SANE_SIGNED_URL_SECONDS", "300"))
if not 60 <= SANE_SIGNED_URL_SECONDS <= 7 * 24 * 3600:  # S3 signs (SigV4) for at most 7 days
    raise ImproperlyConfigured(f"SANE_SIGNED_URL_SECONDS must be from 60 to 604800, not {SANE_SIGNED_URL_SECONDS}")
if S3_BUCKET:
    _default_storage = {
        "BACKEND": "storages.backends.s3.S3Storage",
        "OPTIONS": {
            "bucket_name": S3_BUCKET,
            "endpoint_url": os.environ.get("SANE_S3_ENDPOINT_URL") or None,
            "region_name": os.environ.get("SANE_S3_REGION") or None,
            "location": os.environ.get("SANE_S3_PREFIX", ""),
            "default_acl": None,
            "querystring_auth": True,  # every URL of the bucket is signed: the bucket stays private
            "querystring_expire": SANE_SIGNED_URL_SECONDS,
            "signature_version": "s3v4",  # SigV4 signs URLs in every region (botocore may pick SigV2 in some)
            "file_overwrite": False,
        },
    }
else:
    _default_storage = {
        "BACKEND": "django.core.files.storage.FileSystemStorage",
        "OPTIONS": {"location": str(MEDIA_ROOT), "base_url": "/" + MEDIA_URL},
    }
STORAGES = {
    "default": _default_storage,
    "staticfiles": {
        "BACKEND": "whitenoise.storage.CompressedStaticFilesStorage"  # also when collectstatic runs as development
    },
}

# --- Celery -----------------------------------------------------------------------------------
# No broker configured: jobs run in-process, eagerly (the embedded default, `make demo`); the admin's
# precompute action runs them in a background thread (tasks.jobs.queue_precompute).
REDIS_URL = os.environ.get("REDIS_URL", "")
CELERY_BROKER_URL = os.environ.get("CELERY_BROKER_URL", "")
CELERY_TASK_ALWAYS_EAGER = not CELERY_BROKER_URL
CELERY_TASK_EAGER_PROPAGATES = True
_redis_results = REDIS_URL or (CELERY_BROKER_URL if CELERY_BROKER_URL.startswith("redis") else "")
CELERY_RESULT_BACKEND = os.environ.get("CELERY_RESULT_BACKEND", _redis_results or "django-db")
CELERY_RESULT_EXTENDED = True

# --- cache (the API's rate-limit counters) ----------------------------------------------------
# Redis when REDIS_URL is set, so every gunicorn worker shares one count; local memory otherwise.
CACHES = {"default": {"BACKEND": "django.core.cache.backends.redis.RedisCache", "LOCATION": REDIS_URL,
                      "KEY_PREFIX": "sane"}
          if REDIS_URL else {"BACKEND": "django.core.cache.backends.locmem.LocMemCache", "LOCATION": "sane"}}

# --- limits of the tool's costly endpoints (tasks/api/throttles.py, tasks/actions/annotation/engine.py)
# Requests per capability link (or per logged-in user) and per scope; "" turns a scope's limit off.
SANE_API_RATES = {
    "oneclick": os.environ.get("SANE_RATE_ONECLICK", "120/min"),  # one-click, re-fit and height, together
    "track": os.environ.get("SANE_RATE_TRACK", "60/min"),
    "sync": os.environ.get("SANE_RATE_SYNC", "360/min"),
    "carry": os.environ.get("SANE_RATE_CARRY", "20/min"),  # carry to the end, interpolation, track size
}
# Boxes to carry and obstacles in one track request: more than any real frame holds.
SANE_TRACK_MAX_BOXES = int(os.environ.get("SANE_TRACK_MAX_BOXES", "200"))
SANE_TRACK_MAX_OBSTACLES = int(os.environ.get("SANE_TRACK_MAX_OBSTACLES", "200"))
# Carry to the end / interpolation: box-frames per request (refused beyond, before any work), and the
# seconds after which a carry stops where it is (reason "limit"); frames a track-size request reads.
SANE_CARRY_MAX_STEPS = int(os.environ.get("SANE_CARRY_MAX_STEPS", "1000"))
SANE_CARRY_MAX_SECONDS = float(os.environ.get("SANE_CARRY_MAX_SECONDS", "4"))
SANE_TRACK_SIZE_MAX_BOXES = int(os.environ.get("SANE_TRACK_SIZE_MAX_BOXES", "100"))

# --- REST API ---------------------------------------------------------------------------------
REST_FRAMEWORK = {
    "DEFAULT_SCHEMA_CLASS": "drf_spectacular.openapi.AutoSchema",
    "DEFAULT_AUTHENTICATION_CLASSES": ["rest_framework.authentication.SessionAuthentication"],
    "DEFAULT_PERMISSION_CLASSES": ["rest_framework.permissions.IsAuthenticated"],
    # every API error as {"detail": "...", "errors": {...}} (tasks.api.errors)
    "EXCEPTION_HANDLER": "tasks.api.errors.exception_handler",
}
# request bodies: at most 2.5 MB (the API answers 413 above; the tool's sync batches are far smaller)
DATA_UPLOAD_MAX_MEMORY_SIZE = 2_621_440
SPECTACULAR_SETTINGS = {
    "TITLE": "SAnE platform API",
    "DESCRIPTION": "LiDAR 3D box annotation: scenes, frames, one-click, tracking, QA.",
    "VERSION": "0.1.0",
    # the docs pages load Swagger UI / Redoc from drf-spectacular-sidecar's static files, not a CDN
    "SWAGGER_UI_DIST": "SIDECAR",
    "SWAGGER_UI_FAVICON_HREF": "SIDECAR",
    "REDOC_DIST": "SIDECAR",
    # no online validator badge: Swagger UI would send the schema URL to validator.swagger.io
    "SWAGGER_UI_SETTINGS": {"deepLinking": True, "validatorUrl": None},
    # the answers' "frame" and the assignment's "motion_frame" are one choice set: one name
    "ENUM_NAME_OVERRIDES": {"MotionFrameEnum": "tasks.api.serializers.fields.MOTION_FRAMES"},
}

# --- engine data ------------------------------------------------------------------------------
SANE_DATA_DIR = os.environ.get("SANE_DATA_DIR", str(BASE_DIR.parent / "shared" / "data"))
# The learned segmenter that scores proposals ("" = the engine's default, sane.proposals.DEFAULT_SCORER;
# "none" keeps the geometric confidence) and the score below which the tool hides a proposal
# ("" = sane.proposals.MIN_SHOWN_SCORE).
SANE_PROPOSAL_SCORER = os.environ.get("SANE_PROPOSAL_SCORER", "").strip()
SANE_PROPOSAL_MIN_SCORE = os.environ.get("SANE_PROPOSAL_MIN_SCORE", "").strip()
# Training a project's segmenter from its accepted labels (tasks.actions.training): the defaults under a
# run's own settings (steps, synthetic frames added, device cpu | cuda | auto, seeds whose spread
# promotion must beat, steps between checkpoints), the least margin a candidate must win by on the
# held-back frames, the folder shared datasets must lie under, and how often a delivery of the job that
# found the project busy asks again (seconds; below the broker's visibility timeout).
SANE_TRAINING_STEPS = int(os.environ.get("SANE_TRAINING_STEPS", "1000"))
SANE_TRAINING_SYNTHETIC = int(os.environ.get("SANE_TRAINING_SYNTHETIC", "100"))
SANE_TRAINING_DEVICE = os.environ.get("SANE_TRAINING_DEVICE", "auto").strip() or "auto"
SANE_TRAINING_SEEDS = [int(s) for s in env_list("SANE_TRAINING_SEEDS", ["0", "1"])]
SANE_TRAINING_CHECKPOINT_EVERY = int(os.environ.get("SANE_TRAINING_CHECKPOINT_EVERY", "100"))
SANE_TRAINING_MIN_MARGIN = float(os.environ.get("SANE_TRAINING_MIN_MARGIN", "0.01"))
SANE_TRAINING_DATA_ROOT = os.environ.get("SANE_TRAINING_DATA_ROOT", "").strip() or SANE_DATA_DIR
SANE_TRAINING_BUSY_RECHECK_SECONDS = int(os.environ.get("SANE_TRAINING_BUSY_RECHECK_SECONDS", "120"))
# Frames whose one-click context each web process keeps in memory (LRU; ~10 MB per KITTI frame).
SANE_CONTEXT_CACHE_FRAMES = int(os.environ.get("SANE_CONTEXT_CACHE_FRAMES", "8"))
# ... and at most this many megabytes of them (~50-80 MB per frame of a million points; the newest stays).
SANE_CONTEXT_CACHE_MB = float(os.environ.get("SANE_CONTEXT_CACHE_MB", "512"))
# Import limits (sane.io.limits.ReadLimits), checked before a point file is read whole.
SANE_MAX_POINTS_PER_FRAME = int(os.environ.get("SANE_MAX_POINTS_PER_FRAME", "2000000"))
SANE_MAX_POINT_FILE_BYTES = int(os.environ.get("SANE_MAX_POINT_FILE_BYTES", str(200 * 1024 * 1024)))

# --- security (production) --------------------------------------------------------------------
if PRODUCTION:
    SECURE_PROXY_SSL_HEADER = ("HTTP_X_FORWARDED_PROTO", "https")
    SECURE_SSL_REDIRECT = env_bool("SECURE_SSL_REDIRECT", True)
    SESSION_COOKIE_SECURE = True
    CSRF_COOKIE_SECURE = True
    SECURE_HSTS_SECONDS = int(os.environ.get("SECURE_HSTS_SECONDS", "31536000"))
    SECURE_HSTS_INCLUDE_SUBDOMAINS = True
    SECURE_HSTS_PRELOAD = True
    SECURE_CONTENT_TYPE_NOSNIFF = True
    SECURE_REFERRER_POLICY = "same-origin"

# One console handler, on the root logger. Django's own "django" logger would print to its console
# handler and then again through the root's (every line twice): it gets no handler of its own here and
# passes its records up. "django.server" (runserver's request lines) keeps Django's handler and does
# not propagate, so it too is printed once.
LOGGING = {
    "version": 1,
    "disable_existing_loggers": False,
    "handlers": {"console": {"class": "logging.StreamHandler"}},
    "root": {"handlers": ["console"], "level": os.environ.get("LOG_LEVEL", "INFO")},
    "loggers": {"django": {"handlers": [], "level": os.environ.get("LOG_LEVEL", "INFO"), "propagate": True}},
}
