# Two entry points, each self-contained on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
EXTRAS ?= dev,docs,deep,ray,ltl,sb3,minigrid

.PHONY: run test test-slow lint docs bench clean

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -c constraints.txt -e ".[$(EXTRAS)]"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/abshape reproduce all --out results

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples tools
	$(BIN)/mypy
	$(BIN)/lint-imports

# The documentation site (mkdocs.yml): guide, design notes and the API reference from the
# docstrings, into site/. --strict: any warning (a broken link, a bad docstring) fails the build.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet --site-dir site

# The docs step has just built site/ with --strict: tests/test_docs_site.py checks that build.
# The suite runs on TEST_WORKERS pytest-xdist workers, a test file to a worker (a module's
# fixtures are built once); TEST_WORKERS=0 runs it in this process. The project's bytecode is
# cached (gitignored __pycache__) even where PYTHONDONTWRITEBYTECODE is set: each worker and
# each CLI subprocess of the tests would compile abshape and rewrite the tests' asserts again.
TEST_WORKERS ?= 2
test: lint docs
	ABSHAPE_DOCS_SITE=site PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_vi.py --json
	$(BIN)/python benchmarks/bench_tabular.py --json

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache site build dist
	find src -name "*.nb[ic]" -delete  # numba caches (they miss edits of inlined callees)
