# Two commands do all the set-up on a fresh machine with Python 3.11:
#   make run    create .venv, install repro, run the main job (experiment=quadrotor_psi3)
#   make test   create .venv, install repro with the test extras, run the tests
#   make mutants  apply small semantic mutations of src/ to copies of the tree and report survivors
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
EXPERIMENT ?= quadrotor_psi3

.PHONY: run test mutants venv install install-test bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip

venv: $(BIN)/python

install: venv
	$(BIN)/python -m pip install -e .

install-test: venv
	$(BIN)/python -m pip install -e '.[test]'

run: install
	$(BIN)/python -m repro experiment=$(EXPERIMENT)

test: install-test
	$(BIN)/python -m pytest -q

# mutation check of the tests: each mutant of src/repro applied to a copy of the tree (issue 12)
mutants: install-test
	$(BIN)/python tests/mutants.py

bench: install
	$(BIN)/python benchmarks/bench_synthesis.py

clean:
	rm -rf $(VENV) outputs multirun build dist src/*.egg-info
