# Quick start: `make demo` and `make test`. Both set up what they need on first use:
# the system libraries (OSMesa for offscreen OpenGL, libusb for Open3D) and a virtual
# environment in .venv with exactly the versions in requirements.lock (the versions the
# suite passes with), reinstalled whenever the lock or pyproject.toml is newer than it.
# `make test-latest` runs the same checks against the newest versions pyproject.toml's
# ranges allow, in .venv-latest; `make lock` rewrites requirements.lock.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
LATEST_VENV := .venv-latest
STAMP := $(VENV)/.grainsim-installed
LOCK := requirements.lock
EXTRAS := dev,synthesis,ray,ros
# The Python minor version the lock is made for and the suite is run on.
SUPPORTED_PYTHON := 3.11
# The locking tool, pinned so that the same registry state gives the same lock.
UV_VERSION := 0.13.15
SYSTEM_PACKAGES := libosmesa6 libusb-1.0-0
comma := ,

# ruff, mypy and the fast tests, with the tools of the virtual environment $(1).
define CHECKS
	$(1)/bin/ruff check .
	$(1)/bin/ruff format --check .
	$(1)/bin/mypy
	$(1)/bin/python -m pytest -W error -m "not slow"
endef

.PHONY: demo test test-slow test-latest lock python-version system-deps

# The full evaluation: scenario A closed loop with the stereo IPM and fusion.
demo: system-deps $(STAMP)
	$(VENV)/bin/grainsim loop scenario_a --perception stereo+fusion --out out/demo --rerun out/demo/scenario_a.rrd

test: system-deps $(STAMP)
	$(call CHECKS,$(VENV))

# The closed-loop runs that take minutes (seed 6.3.3 at 1280 x 720); CI runs them too.
test-slow: system-deps $(STAMP)
	$(VENV)/bin/python -m pytest -W error -m slow

# The newest versions the ranges allow: finds drift before a new user does. Not in CI.
test-latest: python-version system-deps
	rm -rf $(LATEST_VENV)
	$(PYTHON) -m venv $(LATEST_VENV)
	$(LATEST_VENV)/bin/pip install --quiet --upgrade -e '.[$(EXTRAS)]'
	$(LATEST_VENV)/bin/pip freeze --exclude-editable > $(LATEST_VENV)/versions.txt
	@echo "newest versions: $(LATEST_VENV)/versions.txt (diff it against $(LOCK))"
	$(call CHECKS,$(LATEST_VENV))
	$(LATEST_VENV)/bin/python -m pytest -W error -m slow

# Rewrites the lock from pyproject.toml's ranges and the registry's newest versions; run
# `make test` and `make test-slow` after it and commit the lock only when both pass.
lock: python-version
	$(PYTHON) -m venv $(VENV)-lock
	$(VENV)-lock/bin/pip install --quiet uv==$(UV_VERSION)
	$(VENV)-lock/bin/uv pip compile pyproject.toml $(patsubst %,--extra %,$(subst $(comma), ,$(EXTRAS))) \
	  --python-version $(SUPPORTED_PYTHON) --custom-compile-command 'make lock' --quiet -o $(LOCK)
	rm -rf $(VENV)-lock

$(STAMP): pyproject.toml $(LOCK) | python-version
	rm -rf $(VENV)
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --no-deps -r $(LOCK)
	$(VENV)/bin/pip install --quiet --no-deps -e .
	$(VENV)/bin/pip check
	touch $(STAMP)

# Stops with one line on a Python the lock was not made for.
python-version:
	@version=$$($(PYTHON) -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null) || \
	  { echo "$(PYTHON) not found: grainsim needs Python $(SUPPORTED_PYTHON) (set PYTHON=/path/to/python$(SUPPORTED_PYTHON))" >&2; exit 1; }; \
	if [ "$$version" != "$(SUPPORTED_PYTHON)" ]; then \
	  echo "$(PYTHON) is Python $$version; grainsim supports Python $(SUPPORTED_PYTHON) (set PYTHON=/path/to/python$(SUPPORTED_PYTHON))" >&2; \
	  exit 1; \
	fi

# Installs the missing system packages when run as root; otherwise names the command.
system-deps:
	@missing=""; \
	for pkg in $(SYSTEM_PACKAGES); do \
	  dpkg-query -W -f='$${Status}' $$pkg 2>/dev/null | grep -q 'install ok installed' || missing="$$missing $$pkg"; \
	done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then \
	    echo "installing system packages:$$missing"; \
	    DEBIAN_FRONTEND=noninteractive apt-get update -qq && \
	    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends$$missing >/dev/null; \
	  else \
	    echo "missing system packages:$$missing; run: sudo apt-get install -y$$missing" >&2; \
	    exit 1; \
	  fi; \
	fi
