# Quick start: `make demo` and `make test` set up their own environment in .venv.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# Keep DDS traffic on loopback; tests pick their own ROS_DOMAIN_ID per process graph.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 42

.PHONY: test test-fast demo lint bench clean

$(BIN)/.installed: requirements.txt setup.py setup.cfg package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	touch $@

lint: $(BIN)/.installed
	$(BIN)/ruff check accompany_ros test
	$(BIN)/mypy accompany_ros

test: lint
	$(BIN)/pytest

# everything but the tests that start processes or a DDS graph, and the long in-process ones
test-fast: lint
	$(BIN)/pytest -m "not graph and not slow"

demo: $(BIN)/.installed
	$(BIN)/accompany demo

bench: $(BIN)/.installed
	$(BIN)/accompany bench table3
	$(BIN)/accompany bench table4 --trials 200 --seed 1

clean:
	rm -rf $(VENV) build install log *.egg-info
