# Two commands on a fresh machine: `make demo` and `make test`.
# Each creates .venv when missing and installs the project into it.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test test-all bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	$(PY) -m lpv_ros.ros_layout install --prefix $(VENV)
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/lpv-design demo

test: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q

test-all: $(STAMP)
	$(PY) -m pytest -q -m ""

bench: $(STAMP)
	OPENBLAS_NUM_THREADS=1 $(PY) bench/run_all.py

clean:
	rm -rf build
