# Two commands on a fresh machine:  make demo   and   make test
# Both create .venv (Python 3.11-3.13) and install ROS 2 Jazzy wheels and road_id into it.
SHELL := /bin/bash
VENV := $(CURDIR)/.venv
VPY := $(VENV)/bin/python
DEPS_STAMP := $(VENV)/.deps-stamp
PYTHON ?= $(shell for p in python3.11 python3.12 python3.13 python3; do \
	command -v $$p >/dev/null 2>&1 && $$p -c 'import sys; sys.exit(not (3, 11) <= sys.version_info[:2] <= (3, 13))' 2>/dev/null && echo $$p && break; done)

# The venv is the ament prefix: share/ament_index and lib/road_id live in it.
export AMENT_PREFIX_PATH := $(VENV)
# Keep DDS traffic on this machine unless the caller chose otherwise.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export PATH := $(VENV)/bin:$(PATH)

.PHONY: install demo test bench lint clean

install: $(DEPS_STAMP)
	@$(VPY) -m pip install --quiet --no-deps --force-reinstall --no-build-isolation .
	@rm -rf build road_id.egg-info

$(DEPS_STAMP): requirements.txt
	@test -n "$(PYTHON)" || { echo "error: need Python 3.11, 3.12 or 3.13 on PATH" >&2; exit 2; }
	@test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install --quiet --upgrade pip setuptools wheel
	$(VPY) -m pip install --quiet -r requirements.txt
	@touch $@

demo: install
	road-id demo

test: install lint
	@bash tools/ensure_chromium.sh
	$(VPY) -m pytest

bench: install
	$(VPY) -m benchmarks

# Style gate (ruff.toml: 99 columns, pep257 docstrings, import order), run before the tests.
LINT_PATHS := road_id msg_adapters test benchmarks
lint: $(DEPS_STAMP)
	@status=0; \
	$(VPY) -m ruff check $(LINT_PATHS) || status=1; \
	$(VPY) -m ruff format --check $(LINT_PATHS) || status=1; \
	exit $$status

clean:
	rm -rf $(VENV) build install log road_id.egg-info
