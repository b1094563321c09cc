# Two entry points set up everything on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# The versions the suite was last run against; `make lock` refreshes them.
CONSTRAINTS := requirements/constraints.txt

.PHONY: demo test test-quick docs bench lint typecheck venv browser lock clean

$(STAMP): pyproject.toml $(CONSTRAINTS)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c $(CONSTRAINTS) -e ".[dev]"
	touch $(STAMP)

# Newest versions within pyproject.toml's ranges, in a fresh environment, written to
# $(CONSTRAINTS); run `make test` afterwards and commit both if it passes.
lock:
	rm -rf build/lock-venv
	$(PYTHON) -m venv build/lock-venv
	build/lock-venv/bin/python -m pip install --quiet --upgrade pip
	build/lock-venv/bin/python -m pip install --quiet -e ".[dev]"
	{ sed -n '1,3p' $(CONSTRAINTS); build/lock-venv/bin/python -m pip freeze --exclude-editable \
	  | grep -v '^scalesync'; } > $(CONSTRAINTS).new
	mv $(CONSTRAINTS).new $(CONSTRAINTS)
	rm -rf build/lock-venv

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/python examples/paper_examples.py output/paper
	$(BIN)/scalesync sweep example1 --out output/campaign-example1
	$(BIN)/scalesync report output/campaign-example1

# Long (tens of minutes on 2 cores), resumable: see benchmarks/README.md.
bench: $(STAMP)
	$(BIN)/python benchmarks/engine.py benchmarks/results/engine
	$(BIN)/python benchmarks/accuracy.py benchmarks/results/accuracy
	$(BIN)/python benchmarks/tuning.py benchmarks/results/tuning
	$(BIN)/python benchmarks/deployment.py benchmarks/results/deployment

lint: $(STAMP)
	$(BIN)/ruff format --check src tests examples benchmarks
	$(BIN)/ruff check src tests examples benchmarks

typecheck: $(STAMP)
	$(BIN)/mypy

# The campaign report is checked in headless Chromium (Debian's package).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  if [ "$$(id -u)" = 0 ]; then \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; \
	  else echo "install Chromium (Debian: apt-get install chromium) for the report test"; exit 1; fi; }

# The documentation site (Sphinx, numpydoc, sphinx-gallery): warnings are errors.
# docs/ is a folder, so the target is phony; open docs/_build/html/index.html.
docs: $(STAMP)
	$(BIN)/sphinx-build -W --keep-going -q -b html docs docs/_build/html

# On every core (pytest-xdist); the tests that share the session's compiled designs run
# on one worker, which compiles each of their kernels once (see tests/conftest.py). One
# BLAS thread a worker (the workers fill the cores); the slowest tests are listed.
test: $(STAMP) browser lint typecheck docs
	OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1 \
	  $(BIN)/python -m pytest -q -n auto --dist loadgroup --durations=15

# The suite without the tests marked slow (each over about 20 s): a few minutes.
test-quick: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --dist loadgroup -m "not slow"

clean:
	rm -rf $(VENV) build dist src/*.egg-info .pytest_cache .mypy_cache .ruff_cache \
	  docs/_build docs/auto_examples docs/generated docs/sg_execution_times.rst
