# Two entry points: `make demo` and `make test`. Both build .venv on first use.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# The parts of the one import package, etswarm: the top-level folders, each linked as etswarm/<part>
PARTS := topology bus faults security agents figures recorder coordinator api cli
# compileall does not follow links, so each part is named through its link (the paths tracebacks show)
PACKAGES := etswarm $(addprefix etswarm/,$(PARTS))

# The tests' outside tools, installed into the checkout (nothing system-wide): docker-compose in a
# pinned tool venv (its command alone on the tests' PATH), the Foxglove client from its lockfile.
TOOLS := .tools
COMPOSE_VERSION := 1.29.2
COMPOSE := $(TOOLS)/bin/docker-compose
LIVE_CLIENT := tests/live/node_modules/.installed

.PHONY: demo test test-fast lint typecheck bench mutation clean native tools docs

# The install compiles the sources too: an editable install leaves them uncompiled, and with
# PYTHONDONTWRITEBYTECODE set every agent process would compile them again (0.2 s of CPU and 1 MiB
# each, times a thousand).
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	$(BIN)/python -m compileall -q $(PACKAGES) > /dev/null
	touch $(STAMP)

# The compiled kernel: the modules each package names in COMPILED (31: the exact clock, the agent's and
# the recorder's message paths) compiled by mypyc from their own sources
# into native/ (tools/native.py; nothing to do when current, pure Python without a C compiler), and
# the bytecode of any source added since the install.
native: $(STAMP)
	$(BIN)/python tools/native.py
	$(BIN)/python -m compileall -q $(PACKAGES) > /dev/null

# The paper's leaderless swarm as OS processes over zenoh: counts, verification, recording.
demo: native
	$(BIN)/etswarm check paper-g1
	$(BIN)/etswarm run paper-g1 --x0-seed 0 --out out/demo --force
	$(BIN)/etswarm inspect out/demo/recording.mcap
	@echo "etswarm is .venv/bin/etswarm: run it so, or activate the venv first (. .venv/bin/activate)"

$(COMPOSE): tools/compose-requirements.txt
	rm -rf $(TOOLS)/compose
	$(PYTHON) -m venv $(TOOLS)/compose
	$(TOOLS)/compose/bin/python -m pip install --quiet --no-deps docker-compose==$(COMPOSE_VERSION)
	$(TOOLS)/compose/bin/python -m pip install --quiet -r tools/compose-requirements.txt
	mkdir -p $(TOOLS)/bin
	ln -sf ../compose/bin/docker-compose $(COMPOSE)

$(LIVE_CLIENT): tests/live/package.json tests/live/package-lock.json
	npm ci --prefix tests/live --no-audit --no-fund --silent
	touch $(LIVE_CLIENT)

tools: $(COMPOSE) $(LIVE_CLIENT)

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/lint-imports --no-cache
	$(BIN)/python tools/check_sizes.py
	$(BIN)/python tools/count_any.py

typecheck: $(STAMP)
	$(BIN)/mypy

# The API reference (docs/api: Sphinx, autodoc and napoleon over the public API's numpydoc), HTML in
# build/docs; any warning is an error.
docs: $(STAMP)
	$(BIN)/python -m sphinx -W --keep-going -q -b html docs/api build/docs

# Every test, slow ones included (no -m filter), with the tools above first on PATH.
test: lint typecheck docs native tools
	PATH="$(CURDIR)/$(TOOLS)/bin:$$PATH" $(BIN)/python -m pytest

# The layers that start no process and open no zenoh session (pure, threads; tests/conftest.py).
test-fast: native
	$(BIN)/python -m pytest -m "not processes and not slow"

# Mutation testing of the pure cores with the fast tests (mutmut 3; not part of `make test`), then
# the score per module (tools/mutation.py; it fails below 90% in a module). mutmut keeps its verdicts
# in mutants/: a second run tests only what changed. Two mutants at a time (MUTATION_JOBS, one per core).
# The modules: pyproject.toml's [tool.mutmut] only_mutate, the one list of them.
MUTATION_JOBS ?= 2
mutation: $(STAMP)
	$(BIN)/python tools/mutation.py --jobs $(MUTATION_JOBS)

bench: native
	$(BIN)/python bench/simulate.py
	$(BIN)/python bench/runtime.py
	$(BIN)/python bench/faults.py
	$(BIN)/python bench/figures.py

clean:
	rm -rf $(VENV) $(TOOLS) tests/live/node_modules out mutants native .pytest_cache .mypy_cache .ruff_cache
