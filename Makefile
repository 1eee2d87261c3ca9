# The two commands of the README: `make demo` and `make test`.
# Each creates or refreshes the virtual environment at .venv and installs the package into it.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
DATA ?= synthetic

.PHONY: venv demo test clean

venv:
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@$(BIN)/python -m pip install --quiet --disable-pip-version-check "torch==2.13.0"
	@$(BIN)/python -m pip install --quiet --disable-pip-version-check -e ".[test,export]"

demo: venv
	$(BIN)/dmmgan demo --data $(DATA)

test: venv
	$(BIN)/python -m pytest tests src

clean:
	rm -rf $(VENV) runs outputs
