# Two commands do all the set-up: `make run` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= out
TEST_WORKERS ?= auto

.PHONY: run test lint bench docs constraints clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

# constraints.txt pins the runtime dependencies at tested versions (tools/constraints.py)
$(VENV)/.installed: pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/python -m pip install -q -c constraints.txt -e .
	touch $@

$(VENV)/.installed-test: pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[test,dask,live]'
	touch $@ $(VENV)/.installed

$(VENV)/.installed-docs: pyproject.toml constraints.txt | $(BIN)/python
	$(BIN)/python -m pip install -q -c constraints.txt -e '.[docs]'
	touch $@

run: $(VENV)/.installed
	$(BIN)/fdi campaign run small --out $(OUT)/small

# the default suite on one worker process per core (pytest-xdist); tests/conftest.py groups
# a file's tests on one worker (its module fixtures run once) but spreads the free tests of
# the longest files, hands those files out first and compiles the numba kernels once;
# `make test TEST_WORKERS=0` runs in one
test: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup --no-loadscope-reorder

lint: $(VENV)/.installed-test
	$(BIN)/ruff check fdi tests benchmarks tools
	$(BIN)/ruff format --check fdi tests benchmarks tools
	$(BIN)/mypy

bench: $(VENV)/.installed
	$(BIN)/python benchmarks/throughput.py

# the documentation site into site/, every warning an error
docs: $(VENV)/.installed-docs
	$(BIN)/mkdocs build --strict --site-dir site

# re-pin constraints.txt at the versions installed in .venv
constraints: $(VENV)/.installed
	$(BIN)/python tools/constraints.py

clean:
	rm -rf $(VENV) $(OUT) site
