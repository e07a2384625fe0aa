# The two commands (README): `make demo` runs the simulated handover, `make test` the tests.
# Both create the virtual environment .venv inside the repository on first use and install
# the project into it (editable), with torch pinned to the CPU build (torch==2.13.0).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint setup clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev,real]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/handover demo $(ARGS)

test: $(STAMP)
	$(BIN)/pytest
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

clean:
	rm -rf $(VENV) runs
