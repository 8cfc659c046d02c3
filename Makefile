# Two entry points: `make demo` and `make test`. Both create or update .venv through `make install`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install browser test test-heavy lint demo docs clean

install: $(STAMP)

# The CPU torch is installed first and pinned by constraints.txt, so that no dependency can
# replace it with a multi-GB CUDA build. EXTRAS are what the tests use: the environment families
# they train on, the loggers they log to (tensorboard, mlflow-skinny, wandb) and the docs tools
# they build with.
EXTRAS := dev,pettingzoo,magent2,loggers,docs
$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -c constraints.txt -e ".[$(EXTRAS)]"
	touch $(STAMP)

# The report tests render the HTML page in Debian's headless Chromium.
browser:
	command -v chromium >/dev/null || (apt-get update -qq && apt-get install -y -qq chromium)

lint: install
	$(BIN)/ruff check src tests benchmarks examples docs results
	$(BIN)/ruff format --check src tests benchmarks examples docs results
	$(BIN)/mypy

# `make test` is the suite without the tests marked heavy (other environment families'
# training loops, multi-node clusters, preemption of real runs), in under 10 minutes;
# `make test-heavy` runs those, and CI (.ci/run) runs both.
test: lint browser
	$(BIN)/pytest -m "not heavy"

test-heavy: install browser
	$(BIN)/pytest -m heavy

demo: install
	$(BIN)/collab demo

# The documentation site, into site/ (mkdocs.yml sets strict: a warning fails the build).
docs: install
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

clean:
	rm -rf $(VENV) demo site
