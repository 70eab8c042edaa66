# Two commands on a fresh machine: `make demo` and `make test`.
# Each creates .venv when missing and installs the project into it.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# ROS 2 install space in the venv: lib/<pkg>/<exe> wrappers, ament markers, setup.bash
LAYOUT := $(VENV)/setup.bash

.PHONY: demo test test-all bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $(STAMP)

$(LAYOUT): $(STAMP) lpv_ros/ros_layout.py $(wildcard ros/*/package.xml ros/resource/* params/*_node.yaml)
	$(PY) -m lpv_ros.ros_layout install --prefix $(VENV) >/dev/null

demo: $(LAYOUT)
	$(VENV)/bin/lpv-design demo

# Two passes: everything but the wall-clock ROS tests on 2 pytest-xdist workers (one test file
# per worker at a time), then the `realtime` tests serially, without parallel load. Both run;
# the target fails if either does. LPV_TEST_SHARED_DIR lets both passes share the session's
# designed controller (tests/conftest.py: once_per_run).
test: $(LAYOUT)
	shared=$$(mktemp -d) && export LPV_TEST_SHARED_DIR=$$shared OPENBLAS_NUM_THREADS=1; \
	$(PY) -m pytest -q -n 2 --dist loadfile -m "not slow and not realtime"; a=$$?; \
	$(PY) -m pytest -q -m "realtime and not slow"; b=$$?; \
	rm -rf $$shared; test $$a -eq 0 && test $$b -eq 0

test-all: $(LAYOUT)
	$(PY) -m pytest -q -m ""

bench: $(LAYOUT)
	OPENBLAS_NUM_THREADS=1 $(PY) bench/run_all.py

clean:
	rm -rf build
