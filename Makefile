# Two entry points: `make demo` (the main job) and `make test` (every check CI runs).
# Each creates its own virtual environment in .venv on first use.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin

.PHONY: demo test docs bench clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || { echo "nsbcontrol needs Python >= 3.11"; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e .
	touch $@

# the tests also drive the ROS 2 transport over a real middleware (loopback only), the orca
# baseline through RVO2, the MuJoCo world, and build the documentation site, its tutorials and the wheel
$(VENV)/.installed-extras: $(VENV)/.installed
	$(BIN)/python -m pip install --quiet -e '.[dev,ros2,orca,docs,irsim,gym,foxglove,mujoco]'
	touch $@

demo: $(VENV)/.installed
	MPLBACKEND=Agg $(BIN)/nsb run

test: $(VENV)/.installed-extras
	$(BIN)/ruff check src tests bench examples
	$(BIN)/mypy
	MPLBACKEND=Agg $(BIN)/python -m pytest -n auto

# the site alone, into docs/_build/html (the tests build it too, into a temporary folder)
docs: $(VENV)/.installed-extras
	MPLBACKEND=Agg $(BIN)/python -m sphinx -b html -W --keep-going docs docs/_build/html

# bench/ also times IR-SIM's ORCA step and the Robotarium's barrier certificate beside the NSB step
$(VENV)/.installed-bench: $(VENV)/.installed
	$(BIN)/python -m pip install --quiet -e '.[dev,orca,bench]'
	touch $@

bench: $(VENV)/.installed-bench
	MPLBACKEND=Agg $(BIN)/python bench/bench_nsb_velocity.py --sizes 5 50 500 10000 100000 1000000 --plot docs/images/scaling.png
	$(BIN)/python bench/bench_simulation.py
	$(BIN)/python bench/bench_study.py
	$(BIN)/python bench/bench_live.py

clean:
	rm -rf $(VENV) build dist docs/_build .pytest_cache .mypy_cache .ruff_cache
