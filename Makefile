# Two commands matter: `make demo` (set up and run the platform on its embedded default) and
# `make test` (set up and run the whole suite). Both create .venv and node_modules when needed.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
PY     := $(VENV)/bin/python
HOST   ?= 127.0.0.1
PORT   ?= 8000
PYTEST_ARGS ?=
# The exact versions CI ran (pip constraints): every install takes them; `make lock` refreshes the file.
LOCK   := constraints.txt

.PHONY: setup demo test check bench clean lock screenshots load-bench recovery-bench capacity-bench

$(VENV)/.installed: pyproject.toml $(LOCK)
	@echo "==> Python environment ($(VENV)): installing the locked packages ($(LOCK); the first time takes a few minutes)"
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet -c $(LOCK) --upgrade pip
	$(PY) -m pip install --progress-bar on -c $(LOCK) -e '.[dev]'
	touch $@

# Refresh the lock: the newest versions pyproject.toml allows, resolved in a throw-away environment and
# written to $(LOCK) (local version labels such as torch's +cpu dropped, so the file serves any index).
# Review the diff, run `make test`, commit both.
lock:
	@tmp=$$(mktemp -d) && trap 'rm -rf "$$tmp"' EXIT && \
	$(PYTHON) -m venv "$$tmp/venv" && \
	"$$tmp/venv/bin/python" -m pip install --quiet --upgrade pip && \
	"$$tmp/venv/bin/python" -m pip install --quiet -e '.[dev]' && \
	{ printf '# The exact versions CI ran (pip constraints file). Every install uses it:\n'; \
	  printf '#   pip install -c $(LOCK) -e ".[dev]"   (make setup, .ci/run and the Dockerfile do)\n'; \
	  printf '# Refresh with `make lock` (newest versions pyproject.toml allows), then `make test`.\n'; \
	  "$$tmp/venv/bin/python" -m pip freeze --all --exclude-editable | sed -E 's/\+[A-Za-z0-9.]+$$//'; } > $(LOCK).new && \
	mv $(LOCK).new $(LOCK) && echo "wrote $(LOCK): $$(grep -vc '^#' $(LOCK)) packages"

node_modules/.installed: package.json package-lock.json
	@echo "==> JavaScript packages (node_modules): npm ci"
	npm ci --no-audit --no-fund --loglevel=error
	touch $@

setup: $(VENV)/.installed node_modules/.installed

# `make demo PORT=8301`: the server, and the crowd start links publish_tasks and the admin publish, use
# SANE_SITE_URL (default http://HOST:PORT). The admin account keeps its password; RESET_ADMIN=1 sets a new one.
SANE_SITE_URL ?= http://$(HOST):$(PORT)
RESET_ADMIN ?=
DEMO_ADMIN_FILE ?= $(or $(SANE_VAR_DIR),var)/demo-admin.txt

demo: export SANE_SITE_URL := $(SANE_SITE_URL)
demo: setup
	@echo "==> [1/5] database: applying migrations"
	$(PY) manage.py migrate --noinput
	@echo "==> [2/5] admin account"
	$(PY) manage.py bootstrap_admin --remember $(DEMO_ADMIN_FILE)$(if $(filter 1 yes true,$(RESET_ADMIN)), --reset-password)
	@echo "==> [3/5] demo project: import, precompute (about a minute the first time), annotation tasks"
	$(PY) manage.py demo_setup
	@echo "==> [4/5] crowd: publishing the demo tasks on the built-in back end (start links for any marketplace; once)"
	$(PY) manage.py publish_tasks --project Demo --backend builtin
	@echo "==> [5/5] starting the server"
	@$(PY) manage.py demo_summary --remember $(DEMO_ADMIN_FILE)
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

# Capacity (issue 20): the load bench against 1 then 2 gunicorn workers, precompute with 1, 2 and 4 Celery
# processes, one PostgreSQL, Redis and local S3 server (moto) for all; prints one JSON line (minutes).
# The full measurement: make capacity-bench CAPACITY_BENCH_ARGS="--seconds 60 --annotators 50"
CAPACITY_BENCH_ARGS ?=
capacity-bench: setup
	$(PY) scripts/capacity_bench.py $(CAPACITY_BENCH_ARGS)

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
