# invpend: the two Quick start commands.  Everything is installed into .venv.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
OUT    ?= out

.PHONY: run test lint clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# reinstall when the project definition changes
$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	$(BIN)/python -c "import invpend.sim.loop as s; s.warm()"  # compile the engine once (numba cache)
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[test]'
	$(BIN)/python -c "import invpend.sim.loop as s; s.warm()"  # compile the engine once (numba cache)
	$(BIN)/python -c "import invpend.envs as e; e.warm()"  # and the Gymnasium environments' kernels
	touch $@ $(VENV)/.installed

run: $(VENV)/.installed
	$(BIN)/invpend reproduce --out $(OUT)

test: $(VENV)/.installed-test
	$(BIN)/python -m pytest -q

lint: $(VENV)/.installed-test
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
