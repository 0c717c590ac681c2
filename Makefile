# ropeclean-drake: `make demo` runs the thesis comparison, `make test` runs the tests, `make docs` builds the guide.
# Each target creates .venv when it is missing and installs the package into it.
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed
DOCS_STAMP = $(VENV)/.docs-installed

.PHONY: demo test docs bench install clean

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	@touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/ropeclean compare --out results

# the tests in two processes, then the real-time ones alone (they judge deadlines on a quiet machine)
test: $(STAMP)
	$(PY) -m pytest -q -n 2 --dist worksteal -m "not realtime"
	$(PY) -m pytest -q -m realtime

# the user's guide into site/ (MkDocs, strict: a warning fails the build); site/index.html to read it
$(DOCS_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[docs]'
	@touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	$(VENV)/bin/mkdocs build --strict --quiet

bench: $(STAMP)
	@for b in benchmarks/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

clean:
	rm -rf $(VENV) results site .pytest_cache build *.egg-info
