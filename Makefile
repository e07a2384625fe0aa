# The two commands (README): `make demo` runs the simulated handover, `make test` the tests.
# Both create the virtual environment .venv inside the repository on first use and install
# the project into it (editable) with the dev, view and real (ur-rtde) extras, with torch
# pinned to the CPU build (torch==2.13.0), without a pip cache (disk). The viewer's browser test needs Chromium: `make test` installs
# Debian's chromium package when it is missing and it runs as root with apt (CI does);
# elsewhere that test is skipped and says so.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint setup clean chromium

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --no-cache-dir --upgrade pip
	$(BIN)/pip install --quiet --no-cache-dir -e '.[dev,view,real]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(BIN)/handover demo $(ARGS)

# Debian's Chromium for the browser test, if it is missing and can be installed here.
chromium:
	@if command -v chromium >/dev/null 2>&1; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then \
		echo "installing Debian's chromium for the viewer's browser test"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
			apt-get install -y -qq --no-install-recommends chromium >/dev/null \
		&& apt-get clean \
		|| echo "chromium could not be installed: the browser test will be skipped"; \
	else echo "no chromium (apt-get install chromium): the browser test will be skipped"; fi

test: $(STAMP) chromium
	$(BIN)/pytest
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

clean:
	rm -rf $(VENV) runs
