# Quick start: `make demo` (set up, then run the main job on the shipped handover mission)
# and `make test` (set up, then lint and run the tests). Both create .venv on first use.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
OUT ?= out

.PHONY: setup demo test slow bench aba clean

$(BIN)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $@

setup: $(BIN)/.installed

demo: setup
	$(BIN)/stlmission check specs/handover.stl
	$(BIN)/stlmission robustness specs/handover.stl --trajectory specs/examples/handover_trajectory.csv
	$(BIN)/stlmission plan specs/handover.stl --out $(OUT)/handover
	$(BIN)/stlmission simulate specs/handover.stl --plan $(OUT)/handover --disturbance specs/disturbances/gust_toward_obstacle.toml --out $(OUT)/handover/flight
	$(BIN)/stlmission sweep specs/sweeps/quick.toml --workers 2

test: setup
	$(BIN)/ruff check .
	$(BIN)/pytest

slow: setup
	$(BIN)/pytest -m slow

bench: setup
	$(BIN)/pytest -m benchmark -s

# Regenerate the serialised Pinocchio ABA function (needs g++; about 2 minutes).
aba: setup
	bash compiler/vehicles/dynamics_generator/build.sh

clean:
	rm -rf $(VENV) $(OUT) *.egg-info
