# Quick start: `make demo` and `make test`. Both set up what they need on first use:
# the system libraries (OSMesa for offscreen OpenGL, libusb for Open3D) and a virtual
# environment in .venv, refreshed whenever pyproject.toml is newer than it.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.grainsim-installed
SYSTEM_PACKAGES := libosmesa6 libusb-1.0-0

.PHONY: demo test test-slow system-deps

# The full evaluation: scenario A closed loop with the stereo IPM and fusion.
demo: system-deps $(STAMP)
	$(VENV)/bin/grainsim loop scenario_a --perception stereo+fusion --out out/demo --rerun out/demo/scenario_a.rrd

test: system-deps $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy
	$(VENV)/bin/python -m pytest -W error -m "not slow"

# The closed-loop runs that take minutes (seed 6.3.3 at 1280 x 720); CI runs them too.
test-slow: system-deps $(STAMP)
	$(VENV)/bin/python -m pytest -W error -m slow

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install --quiet --upgrade pip
	$(VENV)/bin/pip install --quiet -e '.[dev,synthesis,ray]'
	touch $(STAMP)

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
