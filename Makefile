# followme workspace: `make demo` and `make test` do all of the set-up themselves.
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMP := $(VENV)/.followme-installed
PACKAGES := src/followme_core src/followme_msgs_py src/followme_sim src/followme_nodes
PYTEST_WORKERS ?= 2

# DDS discovery stays on loopback unless the user opts out with FOLLOWME_ALLOW_REMOTE_DDS=1.
ifneq ($(FOLLOWME_ALLOW_REMOTE_DDS),1)
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
endif
export PIP_DISABLE_PIP_VERSION_CHECK := 1
export PYTHONDONTWRITEBYTECODE := 1

.PHONY: all venv demo lint test test-sitl bench lock clean

all: test

$(PY):
	$(PYTHON) -m venv $(VENV)

# Re-runs only when the pins or a package's metadata change: a second `make` installs nothing.
$(STAMP): requirements/constraints.txt requirements/requirements.txt $(addsuffix /setup.py,$(PACKAGES)) $(addsuffix /package.xml,$(PACKAGES)) | $(PY)
	$(PIP) install --quiet -c requirements/constraints.txt -r requirements/requirements.txt
	$(PIP) install --quiet --no-build-isolation --no-deps -c requirements/constraints.txt $(addprefix -e ,$(PACKAGES))
	@# setup.cfg puts entry points in lib/<pkg>/ (where `ros2 run` looks); the CLI also goes on the venv's PATH
	ln -sf ../lib/followme_nodes/followme $(VENV)/bin/followme
	touch $@

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/followme demo

# ruff (ruff.toml) and the import-linter layer contracts (.importlinter)
lint: $(STAMP)
	$(VENV)/bin/ruff check --quiet .
	$(VENV)/bin/lint-imports --no-cache --config .importlinter

test: lint
	$(PY) -m pytest -n $(PYTEST_WORKERS) -m "not sitl" test

# Real ArduCopter SITL in the loop (FOLLOWME_SITL, FOLLOWME_SITL_PARM; docs/real-firmware.md):
# every test starts its SITL instances in a loopback-only network namespace (needs unshare -n).
test-sitl: $(STAMP)
	$(PY) -m pytest -n 0 -m sitl test/sitl

bench: $(STAMP)
	$(PY) -m bench.run_all

# Re-resolve the pins from requirements.txt in a scratch venv.
lock:
	rm -rf /tmp/followme-lock && $(PYTHON) -m venv /tmp/followme-lock
	/tmp/followme-lock/bin/pip install --quiet --report /tmp/followme-lock/report.json -r requirements/requirements.txt
	{ echo "# Exact pins for every package the workspace installs. Regenerate: make lock"; \
	  $(PYTHON) -c 'import json; r = json.load(open("/tmp/followme-lock/report.json")); \
	  print("\n".join(sorted(i["metadata"]["name"] + "==" + i["metadata"]["version"] for i in r["install"])))'; \
	} > requirements/constraints.txt

clean:
	rm -rf $(VENV) build install log .pytest_cache
