# invpend: the two Quick start commands.  Everything is installed into .venv.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= out

.PHONY: run test lint docs clean upgrade-check constraints

# every install takes the releases CI tested (constraints.txt: how to regenerate it is in its header)
PIP := $(BIN)/python -m pip install --quiet -c constraints.txt

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# reinstall when the project definition changes
$(VENV)/.installed: pyproject.toml constraints.txt | $(BIN)/python
	$(PIP) -e .
	$(BIN)/python -c "import invpend.sim.loop as s, invpend.sim.series as i; s.warm(); i.warm()"  # compile the engine and identify's simulator once (numba cache)
	touch $@

$(VENV)/.installed-test: pyproject.toml constraints.txt | $(BIN)/python
	$(PIP) -e '.[test]'
	$(BIN)/python -c "import invpend.sim.loop as s, invpend.sim.series as i; s.warm(); i.warm()"  # compile the engine and identify's simulator once (numba cache)
	$(BIN)/python -c "import invpend.envs as e; e.warm()"  # and the Gymnasium environments' kernels
	touch $@ $(VENV)/.installed

run: $(VENV)/.installed
	$(BIN)/invpend reproduce --out $(OUT)

# the suite on every core (up to 4, pytest-xdist; tests are handed out one by one as workers free up)
test: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q -n auto --maxprocesses=4 --dist worksteal

$(VENV)/.installed-docs: pyproject.toml constraints.txt | $(BIN)/python
	$(PIP) -e '.[docs]'
	$(BIN)/python -c "import invpend.sim.loop as s, invpend.sim.series as i; s.warm(); i.warm()"  # compile the engine and identify's simulator once (numba cache)
	$(BIN)/python -c "import invpend.envs as e; e.warm()"  # and the Gymnasium environments' kernels
	touch $@

# the site: Sphinx, warnings as errors, every notebook executed; then its checks (links, no network, screenshots;
# without Chromium the screenshots are skipped with one line, a failure only with `make docs REQUIRE_BROWSER=1`)
docs: $(VENV)/.installed-docs
	rm -rf docs/_build/html docs/_build/screenshots
	$(BIN)/python -m sphinx -E -W --keep-going -q -b html docs docs/_build/html
	$(BIN)/python docs/check_site.py docs/_build/html --screenshots docs/_build/screenshots $(if $(REQUIRE_BROWSER),--require-browser)
	@echo "the site: docs/_build/html/index.html"

lint: $(VENV)/.installed-test
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# the newest releases (upper bounds lifted) in .venv-upgrade, the fast suite with the patches on and off,
# and what broke (downloads; compiles the engine twice)
upgrade-check:
	PYTHON=$(PYTHON) bash .ci/upgrade-check

# constraints.txt from the venv that passed make test (its header kept)
constraints: $(VENV)/.installed-test
	{ grep '^#' constraints.txt; $(BIN)/python -m pip freeze --exclude-editable; } > constraints.txt.new
	mv constraints.txt.new constraints.txt

clean:
	rm -rf $(VENV) .venv-upgrade $(OUT) .pytest_cache docs/_build docs/_generated docs/reference/api docs/jupyter_execute
