# Two entry points: `make demo` (the main job) and `make test` (every check CI runs).
# Each creates its own virtual environment in .venv on first use.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin

.PHONY: demo test bench clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || { echo "nsbcontrol needs Python >= 3.11"; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $@

# the tests also drive the ROS 2 transport over a real middleware (loopback only) and the
# orca baseline through RVO2
$(VENV)/.installed-extras: $(VENV)/.installed
	$(BIN)/python -m pip install --quiet -e '.[dev,ros2,orca]'
	touch $@

demo: $(VENV)/.installed
	MPLBACKEND=Agg $(BIN)/nsb run

test: $(VENV)/.installed-extras
	$(BIN)/ruff check src tests bench examples
	$(BIN)/mypy
	MPLBACKEND=Agg $(BIN)/python -m pytest

bench: $(VENV)/.installed
	$(BIN)/python bench/bench_nsb_velocity.py
	$(BIN)/python bench/bench_simulation.py
	$(BIN)/python bench/bench_study.py
	$(BIN)/python bench/bench_live.py

clean:
	rm -rf $(VENV) build dist .pytest_cache .mypy_cache .ruff_cache
