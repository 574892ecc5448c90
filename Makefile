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
# The suite runs in TEST_WORKERS pytest-xdist processes, a test file per worker at a time (each
# worker reserves its own ROS domain). Node tests wait on DDS more than they compute, so a third
# worker on 2 cores helps: on this machine size 7:28-8:50 against 8:52-9:45 with two (docs/testing.md).
TEST_WORKERS ?= 3
XDIST := -n $(TEST_WORKERS) --dist loadfile
DEMO_ARGS ?=
# CPU burners for test-stressed: one per core makes the machine behave like a slower one.
BURNERS ?= $(shell nproc 2>/dev/null || echo 2)

.PHONY: venv test test-core test-stressed mutate known-bugs lint demo bench clean
venv: $(STAMP)

# This package's ament prefix inside the venv, as `colcon build --symlink-install` lays it out:
# executables in lib/<pkg>/ (`ros2 run`, launch_ros), launch and config files linked one by one
# under share/<pkg>/ (ros2launch does not follow symlinked directories).
PACKAGE_SHARE := $(VENV)/share/robust_pid_control
PACKAGE_LIB   := $(VENV)/lib/robust_pid_control
# The ROS 2 command line (ros2 run/launch/topic/param) built as wheels for tests, when this
# workplace has them next to the checkout; a user's clone has none and the CLI tests skip.
ROS2_CLI_WHEELS := $(wildcard $(CURDIR)/../shared/ros2-cli-wheels/*.whl)

# Re-installs only when the pinned lists, the package metadata, this recipe or the CLI wheels change.
$(STAMP): requirements-ros.txt requirements-dev.txt requirements-ros-cli.txt setup.py setup.cfg package.xml Makefile $(ROS2_CLI_WHEELS)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip setuptools wheel
	$(BIN)/python -m pip install --quiet -r requirements-ros.txt -r requirements-dev.txt
	$(BIN)/python -m pip install --quiet --no-deps --no-build-isolation -e .
	$(if $(ROS2_CLI_WHEELS),$(BIN)/python -m pip install --quiet --no-deps $(ROS2_CLI_WHEELS))
	$(if $(ROS2_CLI_WHEELS),$(BIN)/python -m pip install --quiet -r requirements-ros-cli.txt)
	# An editable install skips setup.py's data_files and puts the executables in bin/: link
	# them into the venv's prefix (rebuilt from scratch: older venvs had directory links here).
	rm -rf $(PACKAGE_SHARE) $(PACKAGE_LIB)
	mkdir -p $(VENV)/share/ament_index/resource_index/packages $(PACKAGE_SHARE)/config $(PACKAGE_SHARE)/launch $(PACKAGE_SHARE)/urdf $(PACKAGE_LIB)
	for dir in config/robots/*/; do mkdir -p $(PACKAGE_SHARE)/$$dir; done
	ln -sfn $(CURDIR)/resource/robust_pid_control $(VENV)/share/ament_index/resource_index/packages/
	ln -sfn $(CURDIR)/package.xml $(PACKAGE_SHARE)/
	for file in config/*.yaml config/robots/*/*.yaml launch/*.launch.py urdf/*.urdf; do ln -sfn $(CURDIR)/$$file $(PACKAGE_SHARE)/$$file; done
	for name in $$($(BIN)/python -c 'from importlib.metadata import entry_points; print(*(e.name for e in entry_points(group="console_scripts") if e.value.startswith("robust_pid_control.")))'); \
	do ln -sfn $(abspath $(BIN))/$$name $(PACKAGE_LIB)/$$name; done
	touch $@

lint: venv
	$(BIN)/ruff check .

test: venv lint
	$(BIN)/python -m pytest $(XDIST) $(PYTEST_ARGS)

# The pure-core tests only (laws, model, simulation, ...): fast feedback, no ROS processes.
test-core: venv
	$(BIN)/python -m pytest -m core $(PYTEST_ARGS)

# Mutation testing of core/ against the core tests (mutmut, installed on demand; over an hour).
mutate: venv
	VENV=$(abspath $(VENV)) bench/mutation.sh

# Each bug that once survived the core tests, put into a scratch copy: the tests that catch it.
known-bugs: venv
	$(BIN)/python bench/known_bugs.py

# The whole suite while BURNERS busy processes compete for the CPUs: no verdict may depend on speed.
test-stressed: venv lint
	$(BIN)/python test/with_cpu_load.py --burners $(BURNERS) -- $(BIN)/python -m pytest $(XDIST) $(PYTEST_ARGS)

# Repeatable: each run replaces the demo's own previous output, runs/demo/ (and nothing else of runs/).
demo: venv
	$(BIN)/experiment --law all --duration 10 --control-rate 2000 --mode lockstep --output runs/demo --overwrite $(DEMO_ARGS)

bench: venv
	for script in bench/bench_*.py; do $(BIN)/python $$script || exit 1; done

clean:
	rm -rf $(VENV) build install log .pytest_cache
