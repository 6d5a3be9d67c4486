# Two commands do all set-up on a fresh machine (Debian 12, Python 3.11, no ROS):
#   make demo   run the main job (points table, exact simulation of point A)
#   make test   run the whole suite
# Both create .venv if missing and install requirements.txt into it.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.sdfric-installed
OUT    ?= out

.PHONY: demo test venv bench clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check --upgrade "pip>=24"
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $(STAMP)

demo: $(STAMP)
	@mkdir -p $(OUT)
	$(VENV)/bin/sdfric points
	$(VENV)/bin/sdfric simulate --point A --csv $(OUT)/point_A.csv
	$(VENV)/bin/sdfric loop --point A

test: $(STAMP)
	$(PY) -m pytest -q test

bench: $(STAMP)
	$(VENV)/bin/sdfric bench sim --markdown BENCHMARKS.md

clean:
	rm -rf $(VENV) build install log $(OUT) *.egg-info
