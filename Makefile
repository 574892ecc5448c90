# Standalone set-up (no /opt/ros): a project virtualenv with the ROS 2 Jazzy wheels from PyPI.
# On a real ROS 2 install use colcon instead (see README.md).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

# Everything started from here finds the ROS message packages and this package's share/
# through the ament index, and keeps DDS discovery on loopback unless the user chose otherwise.
export AMENT_PREFIX_PATH := $(abspath $(VENV))$(if $(AMENT_PREFIX_PATH),:$(AMENT_PREFIX_PATH))
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
export MPLBACKEND ?= Agg

PYTEST_ARGS ?=
DEMO_ARGS ?=
# CPU burners for test-stressed: one per core makes the machine behave like a slower one.
BURNERS ?= $(shell nproc 2>/dev/null || echo 2)

.PHONY: venv test test-core test-stressed lint demo bench clean
venv: $(STAMP)

# Re-installs only when the pinned lists or the package metadata change.
$(STAMP): requirements-ros.txt requirements-dev.txt setup.py setup.cfg package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip setuptools wheel
	$(BIN)/python -m pip install --quiet -r requirements-ros.txt -r requirements-dev.txt
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	# An editable install skips setup.py's data_files: link them into the venv's share/ the
	# way `colcon build --symlink-install` would, so the ament index finds this package.
	mkdir -p $(VENV)/share/ament_index/resource_index/packages $(VENV)/share/robust_pid_control
	ln -sfn $(CURDIR)/resource/robust_pid_control $(VENV)/share/ament_index/resource_index/packages/
	for item in package.xml config launch; do ln -sfn $(CURDIR)/$$item $(VENV)/share/robust_pid_control/; done
	touch $@

lint: venv
	$(BIN)/ruff check .

test: venv lint
	$(BIN)/python -m pytest $(PYTEST_ARGS)

# The pure-core tests only (laws, model, simulation, ...): fast feedback, no ROS processes.
test-core: venv
	$(BIN)/python -m pytest -m core $(PYTEST_ARGS)

# The whole suite while BURNERS busy processes compete for the CPUs: no verdict may depend on speed.
test-stressed: venv lint
	$(BIN)/python test/with_cpu_load.py --burners $(BURNERS) -- $(BIN)/python -m pytest $(PYTEST_ARGS)

demo: venv
	$(BIN)/experiment --law all --duration 10 --control-rate 2000 --mode lockstep --output runs $(DEMO_ARGS)

bench: venv
	for script in bench/bench_*.py; do $(BIN)/python $$script || exit 1; done

clean:
	rm -rf $(VENV) build install log .pytest_cache
