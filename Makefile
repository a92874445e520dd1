# Two commands matter: `make demo` (set up and run the platform on its embedded default) and
# `make test` (set up and run the whole suite). Both create .venv and node_modules when needed.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
PY     := $(VENV)/bin/python
HOST   ?= 127.0.0.1
PORT   ?= 8000
PYTEST_ARGS ?=

.PHONY: setup demo test check bench clean screenshots load-bench recovery-bench

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $@

node_modules/.installed: package.json package-lock.json
	npm ci --no-audit --no-fund --loglevel=error
	touch $@

setup: $(VENV)/.installed node_modules/.installed

demo: setup
	$(PY) manage.py migrate --noinput
	$(PY) manage.py bootstrap_admin
	SANE_SITE_URL=http://$(HOST):$(PORT) $(PY) manage.py demo_setup
	@echo ""
	@echo "SAnE is starting on http://$(HOST):$(PORT)/"
	@echo "  admin (project managers): http://$(HOST):$(PORT)/admin/"
	@echo "  API documentation:        http://$(HOST):$(PORT)/api/docs/"
	@echo ""
	$(PY) manage.py runserver $(HOST):$(PORT)

test: setup
	bash scripts/ensure-chromium.sh
	$(PY) manage.py check
	$(PY) -m pytest $(PYTEST_ARGS); rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "pytest collected no tests: failing" >&2; exit 1; fi; exit $$rc

# Lint (ruff) and the import contracts of pyproject.toml (engine apart from Django, the work apart
# from the crowd, no app importing the project wiring, no import loops). CI runs it before the tests.
check: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports

bench: setup
	$(PY) -m sane.bench iou

# Load benchmark (issue 15): 50 annotators for 60 s against its own gunicorn -w 3, a fresh PostgreSQL
# database and a flushed Redis db (local services on 127.0.0.1); prints one JSON line, cleans up.
LOAD_BENCH_ARGS ?=
load-bench: setup
	$(PY) scripts/load_bench.py --start --annotators 50 --seconds 60 $(LOAD_BENCH_ARGS)

# A Celery worker SIGKILLed mid-precompute: its jobs are done again within 5 minutes (about 5 minutes).
recovery-bench: setup
	$(PY) scripts/recovery_bench.py $(RECOVERY_BENCH_ARGS)

# The README's screenshots (docs/screenshots/*.png): the browser test of one worker's session on the
# real KITTI sequence, its screenshots pointed there (a plain test run writes them to a temporary folder).
screenshots: setup
	bash scripts/ensure-chromium.sh
	$(PY) scripts/screenshots.py

clean:
	rm -rf $(VENV) node_modules var staticfiles .pytest_cache
