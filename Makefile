# make demo: set up .venv, install spacebed, plan the default scenario end to end.
# make test: set up .venv, install spacebed with its test extra, type-check (mypy), run the whole suite.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.spacebed-installed
OUT ?= runs/demo

.PHONY: demo test bench venv clean

venv:
	@if [ -d $(VENV) ] && ! $(BIN)/python -c "import sys" >/dev/null 2>&1; then \
		echo "stale $(VENV): recreating"; rm -rf $(VENV); fi
	@$(MAKE) --no-print-directory $(STAMP)

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

demo: venv
	$(BIN)/spacebed plan dual-arm-reach --out $(OUT) --force

test: venv
	@command -v chromium >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; } || \
		echo "chromium not installed: the browser checks in tests/test_view.py will skip"
	$(BIN)/python -m mypy dynamics planner studies benchmarks tests
	$(BIN)/python -m pytest

bench: venv
	$(BIN)/python -m benchmarks

clean:
	rm -rf $(VENV) runs build *.egg-info
