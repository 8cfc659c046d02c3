# Two entry points: `make demo` and `make test`. Both create or update .venv through `make install`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install browser test lint demo clean

install: $(STAMP)

# The CPU torch is installed first and pinned by constraints.txt, so that no dependency can
# replace it with a multi-GB CUDA build.
$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -c constraints.txt -e ".[dev]"
	touch $(STAMP)

# The report tests render the HTML page in Debian's headless Chromium.
browser:
	command -v chromium >/dev/null || (apt-get update -qq && apt-get install -y -qq chromium)

lint: install
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/ruff format --check src tests benchmarks
	$(BIN)/mypy

test: lint browser
	$(BIN)/pytest

demo: install
	$(BIN)/collab demo

clean:
	rm -rf $(VENV) demo
