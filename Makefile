# Two commands do all set-up on a fresh machine (Debian 12, Python 3.11, no ROS):
#   make demo   run the main job: points table, exact simulation of point A, the three-node ROS loop
#               at A with its bag recorded and analysed, the report
#   make test   run the whole suite
# Both create .venv if missing and install requirements.txt into it.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   ?= .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.sdfric-installed
OUT    ?= out

.PHONY: demo test venv bench bench-ros figures clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check --upgrade "pip>=24"
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation --config-settings editable_mode=compat -e .
	@# compile the numba batch kernel once into its cache (sdfric_ros/core/__pycache__): later processes load it
	$(PY) -c "from sdfric_ros.core.batch import simulate_batch; simulate_batch(1.0, 0.0, 0.0, 1e-3, 0.1, 0.1, duration=0.01)"
	@touch $(STAMP)

demo: $(STAMP)
	@mkdir -p $(OUT)
	$(VENV)/bin/sdfric points
	$(VENV)/bin/sdfric simulate --point A --csv $(OUT)/point_A.csv
	$(VENV)/bin/sdfric loop --point A --record $(OUT)/bags > $(OUT)/loop.txt || { cat $(OUT)/loop.txt; exit 1; }
	@cat $(OUT)/loop.txt
	$(VENV)/bin/sdfric analyze "$$(sed -n 's/^recorded: //p' $(OUT)/loop.txt)"
	$(VENV)/bin/sdfric report --out $(OUT)/report
	@echo "report: $(abspath $(OUT))/report/report.html (and report.md)"

test: $(STAMP)
	$(PY) -m pytest -q test

bench: $(STAMP)
	$(VENV)/bin/sdfric bench sim --markdown BENCHMARKS.md
	$(VENV)/bin/sdfric bench chart --markdown BENCHMARKS.md
	$(VENV)/bin/sdfric bench bag --repeat 2 --markdown BENCHMARKS.md
	$(VENV)/bin/sdfric bench extensions --markdown BENCHMARKS.md
	$(VENV)/bin/sdfric bench estimator --markdown BENCHMARKS.md
	$(VENV)/bin/sdfric bench sweep --markdown BENCHMARKS.md

# the ROS suites (about 25 minutes: signals under load, a 1,000,000-sample soak, 10 minutes realtime)
bench-ros: $(STAMP)
	$(VENV)/bin/sdfric bench ros --markdown BENCHMARKS.md
	$(VENV)/bin/sdfric bench signals --markdown BENCHMARKS.md
	$(VENV)/bin/sdfric bench soak --markdown BENCHMARKS.md
	$(VENV)/bin/sdfric bench realtime --markdown BENCHMARKS.md
	$(VENV)/bin/sdfric bench disk --markdown BENCHMARKS.md

# the README's figures: the report's PNGs copied to docs/figures
figures: $(STAMP)
	$(VENV)/bin/sdfric report --out $(OUT)/report
	@mkdir -p docs/figures
	cp $(OUT)/report/*.png docs/figures/
	$(VENV)/bin/sdfric chart --kind delay --out docs/figures/chart_delay.png
	$(VENV)/bin/sdfric chart --kind basin --tau 2e-3 --kp 0.5 --out docs/figures/basin_A.png
	rm -rf $(OUT)/sweep_robust.zarr
	$(VENV)/bin/sdfric sweep config/sweep_robust.yaml --out $(OUT)/sweep_robust.zarr
	$(VENV)/bin/sdfric chart --kind robust --from $(OUT)/sweep_robust.zarr --out docs/figures/robust_A.png
	$(VENV)/bin/sdfric simulate --point A --fs 2.1e-2 --duration 2 --plot docs/figures/history_static_friction.png
	$(VENV)/bin/sdfric simulate --point A --quantum 1.2272e-2 --duration 2 --plot docs/figures/history_quantum.png

clean:
	rm -rf $(VENV) build install log $(OUT) *.egg-info
