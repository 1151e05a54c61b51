# Dyad Studio. `make serve` sets up and runs the studio; `make test` sets up and runs every check.
# Both build the virtualenv from nothing and install the Debian packages offscreen rendering needs.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
# Mesa's EGL and its software (llvmpipe) driver: MuJoCo renders the robots' cameras with them on CPU.
# postgresql: the server the tests start a throwaway instance of (tests/postgres_support.py), beside SQLite.
APT_PACKAGES := libegl1 libgl1-mesa-dri libgles2 libglvnd0 chromium fonts-dejavu-core fonts-liberation postgresql
export MUJOCO_GL ?= egl

.PHONY: setup system-deps serve demo test lint bench clean

setup: system-deps $(VENV)/.installed

system-deps:
	@missing=""; for p in $(APT_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$p 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[dev]'
	touch $@

serve: setup
	$(VENV)/bin/dyad serve

demo: setup
	$(VENV)/bin/dyad demo

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports --no-cache

# Test files run side by side on every core (pytest-xdist, a file a worker: module fixtures stay shared).
test: setup lint
	$(PY) -m pytest -q -n auto --dist loadfile --durations=15

bench: setup
	$(PY) benchmarks/bench_world.py

clean:
	rm -rf $(VENV) .pytest_cache
