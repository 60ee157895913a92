# The two commands of the README:  make run  (the main job)  and  make test  (linters + tests).
# Both run `make setup` first, which is quick when nothing changed.
SHELL := /bin/bash
.SHELLFLAGS := -e -o pipefail -c
# `make test TESTS=tests/workspace PYTEST_ARGS='-m "not ros"'` narrows the run.
TESTS ?= tests
PYTEST_ARGS ?=

.PHONY: setup test run clean distclean

setup:
	tools/setup.sh

# flake8 runs as tests/test_lint.py (config: .flake8); pytest-timeout guards every test.
test: setup
	source ./activate.sh && python -m pytest $(TESTS) $(PYTEST_ARGS)

# The main job. Until the mission runner (`ros2 run usv_tools mission`) exists, this prints
# the workspace's packages and executables from the ament index.
run: setup
	source ./activate.sh && python tools/workspace_info.py

# Remove the colcon build, install and log trees (the next setup rebuilds every package).
clean:
	rm -rf ros_ws/build ros_ws/install ros_ws/log

# Also remove the venv (the next setup reinstalls every Python package).
distclean: clean
	rm -rf .venv
