# Two commands do all set-up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: run test bench soak browser-deps clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,bench]"
	touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/appliance serve

# The import contracts (pyproject.toml [tool.importlinter]: the layers) first, then the suite
# on two workers (pytest-xdist): most tests wait on the processes they start (emulator, link,
# browser), so two share the 2 cores of the CI machine; --dist loadscope keeps each module
# (and its module-scoped appliance or browser) on one worker, and --no-loadscope-reorder keeps
# the collection's order (tests/conftest.py starts the minutes-long modules first; by default
# xdist would start the modules with the most tests first).
TEST_WORKERS ?= 2
test: $(STAMP)
	$(VENV)/bin/lint-imports --no-cache
	OPENBLAS_NUM_THREADS=1 $(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadscope --no-loadscope-reorder

# Benchmarks print `BENCH <name> <value> <unit>` lines; not part of `make test`.
# Every benchmark runs even when an earlier one fails; the failures are listed at the end
# and make exits non-zero. A subset: make bench BENCHES="bench/bench_learning.py ...".
BENCHES ?= $(wildcard bench/bench_*.py)
bench: $(STAMP)
	@failed=""; \
	for b in $(BENCHES); do \
		echo "== $$b"; \
		OPENBLAS_NUM_THREADS=1 $(PY) $$b || { status=$$?; echo "!! $$b failed (exit status $$status)"; failed="$$failed $$b"; }; \
	done; \
	if [ -n "$$failed" ]; then echo "== benchmarks that failed:$$failed"; exit 1; fi; \
	echo "== all benchmarks ran to the end"

# Long soak runs (pytest -m slow).
soak: $(STAMP)
	$(PY) -m pytest -q -m slow

clean:
	rm -rf $(VENV) .pytest_cache
