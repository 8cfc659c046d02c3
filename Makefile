# Two entry points: `make demo` and `make test`. Both create or update .venv through `make install`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements.lock

.PHONY: install lock browser slurm test test-latest test-heavy lint demo docs clean

install: $(STAMP)

# EXTRAS are what the tests use: the environment families they train on, the loggers they log
# to (tensorboard, mlflow-skinny, wandb), the docs tools they build with, the trainers outside
# BenchMARL they wrap envs for (Stable-Baselines3 with SuperSuit, RLlib, skrl) and the dev tools.
EXTRAS := dev,pettingzoo,magent2,loggers,docs,trainers
comma := ,
# pip's own configuration here names a local folder of wheels (the CPU torch lies there); uv
# does not read pip's configuration, so it is handed the same folder.
FIND_LINKS := $(shell $(PY) -m pip config get global.find-links 2>/dev/null)
UV_FLAGS := --python $(BIN)/python $(foreach f,$(FIND_LINKS),--find-links $(f))
# The uv that installs the lock comes from the lock too, hashes checked by pip.
UV_PIN = awk '/^uv==/ {p = 1; print; next} p && /^    --hash/ {print; next} {p = 0}' $(LOCK)

# .venv is exactly requirements.lock (every package, exact versions and hashes), plus this
# package in editable mode. `uv pip sync` also removes what the lock no longer lists. Unlike
# pip, uv writes no bytecode unless told: without it, and where PYTHONDONTWRITEBYTECODE is set
# (as on the study machines), every process compiles torch and its stack from source again
# (about 6 s of CPU each), so the install compiles it once.
$(STAMP): pyproject.toml $(LOCK) Makefile
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(UV_PIN) > $(VENV)/uv-pin.txt
	$(BIN)/pip install --quiet --no-deps --require-hashes -r $(VENV)/uv-pin.txt
	$(BIN)/uv pip sync --quiet $(UV_FLAGS) --require-hashes --compile-bytecode $(LOCK)
	$(BIN)/uv pip install --quiet $(UV_FLAGS) --no-deps -e .
	touch $(STAMP)

# Regenerate requirements.lock from pyproject.toml after a change of its requirements: it keeps
# the locked versions that still fit. `make lock UPGRADE=1` takes the newest that fit instead.
lock:
	test -x $(BIN)/uv || (test -x $(BIN)/python || $(PY) -m venv $(VENV); $(BIN)/pip install --quiet uv)
	$(BIN)/uv pip compile --quiet $(UV_FLAGS) --no-emit-find-links --generate-hashes \
	  $(foreach e,$(subst $(comma), ,$(EXTRAS)),--extra $(e)) -c constraints.txt \
	  $(if $(UPGRADE),--upgrade) -o $(LOCK) pyproject.toml

# The report tests render the HTML page in Debian's headless Chromium.
browser:
	command -v chromium >/dev/null || (apt-get update -qq && apt-get install -y -qq chromium)

# The Slurm tests start a single-node Slurm (Debian's slurm-wlm and munge) in a network
# namespace of its own (collabmarl.sweep.local_slurm); they need root.
slurm:
	command -v slurmctld >/dev/null || (apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge)

lint: install
	$(BIN)/ruff check src tests benchmarks examples docs results
	$(BIN)/ruff format --check src tests benchmarks examples docs results README.md
	$(BIN)/mypy

# `make test` is the suite without the tests marked heavy (other environment families'
# training loops, multi-node Ray and Slurm clusters, preemption of real runs), in under 10 minutes;
# `make test-heavy` runs those, and CI (.ci/run) runs both.
test: lint browser
	$(BIN)/pytest -m "not heavy"

test-heavy: install browser slurm
	$(BIN)/pytest -m heavy

# Not part of CI: the newest releases that pyproject.toml allows, in a scratch venv, then lint
# and the fast suite. It finds a new release that breaks us before a newcomer does.
LATEST := .venv-latest
test-latest: browser
	rm -rf $(LATEST) && $(PY) -m venv $(LATEST)
	$(LATEST)/bin/pip install --quiet uv
	$(LATEST)/bin/uv pip install --quiet --compile-bytecode --python $(LATEST)/bin/python \
	  $(foreach f,$(FIND_LINKS),--find-links $(f)) -c constraints.txt -e ".[$(EXTRAS)]"
	$(LATEST)/bin/python tests/lockfile.py drift $(LOCK)
	$(LATEST)/bin/ruff check src tests benchmarks examples docs results
	$(LATEST)/bin/ruff format --check src tests benchmarks examples docs results README.md
	$(LATEST)/bin/mypy
	$(LATEST)/bin/pytest -m "not heavy"

demo: install
	$(BIN)/collab demo

# The documentation site, into site/ (mkdocs.yml sets strict: a warning fails the build).
docs: install
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

clean:
	rm -rf $(VENV) $(LATEST) demo site
