# Quick start: `make demo` and `make test` set up their own environment in .venv.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# Keep DDS traffic on loopback; each test process holds ROS domain ids of its own (test/conftest.py).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 42

.PHONY: test test-fast demo lint bench results ablations clean

$(BIN)/.installed: requirements.txt setup.py setup.cfg package.xml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	touch $@

# The control step's modules compiled with mypyc, in place (accompany_ros/core/_compiled.py).
# Same results, about twice as fast; where the build fails (no C compiler) the package
# runs as plain Python, and a compiled module whose source changed never runs.
COMPILED_SOURCES := $(wildcard accompany_ros/core/*.py accompany_ros/core/*/*.py accompany_ros/sim/*.py accompany_ros/harness/*.py)
$(BIN)/.compiled: $(BIN)/.installed $(COMPILED_SOURCES)
	@find accompany_ros -name '*.so' -delete
	@echo "compiling the control step with mypyc (log: $(VENV)/compile.log)"
	@ACCOMPANY_COMPILE=1 $(BIN)/python setup.py -q build_ext --inplace >$(VENV)/compile.log 2>&1 || \
		echo "mypyc build failed (see $(VENV)/compile.log): running plain Python"
	@touch $@

lint: $(BIN)/.installed
	$(BIN)/ruff check accompany_ros test
	$(BIN)/mypy accompany_ros
	$(BIN)/mypy --strict accompany_ros/core accompany_ros/runtime accompany_ros/evaluate

# pytest-xdist: one worker per core (at most 8: each holds a block of ROS domains); a module
# marked xdist_group (a costly module-scoped fixture) stays on one worker
XDIST := -n auto --maxprocesses 8 --dist loadgroup

test: lint $(BIN)/.compiled
	$(BIN)/pytest $(XDIST)

# the edit loop (under half a minute on 2 cores): ruff, and every test but those that start
# processes or a DDS graph and the long in-process ones; `make test` runs mypy and all of them
test-fast: $(BIN)/.compiled
	$(BIN)/ruff check accompany_ros test
	$(BIN)/pytest $(XDIST) -m "not graph and not slow"

demo: $(BIN)/.compiled
	$(BIN)/accompany demo

bench: $(BIN)/.compiled
	$(BIN)/accompany bench table3
	$(BIN)/accompany bench table4 --trials 200 --seed 1

# every bench docs/results.md quotes (about half an hour on 2 cores), their JSON in
# build/results/, then docs/results.md; `accompany bench report --from build/results --write`
# renders again without running
results: $(BIN)/.compiled
	$(BIN)/accompany bench report --write

# each rule off: Table 3, Table 4 and the real walks, rendered into docs/design.md
ablations: $(BIN)/.compiled
	$(BIN)/accompany bench report --ablations --write

clean:
	rm -rf $(VENV) build install log *.egg-info accompany_ros/core/_compiled.json
	find accompany_ros -name '*.so' -delete
