# Two commands do all the set-up on a fresh machine with Python 3.11:
#   make run    create .venv, install repro, run the main job (experiment=quadrotor_psi3)
#   make test   create .venv, install repro with the test extras, run the tests
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
EXPERIMENT ?= quadrotor_psi3

.PHONY: run test venv install install-test bench clean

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

bench: install
	$(BIN)/python benchmarks/bench_synthesis.py

clean:
	rm -rf $(VENV) outputs multirun build dist src/*.egg-info
