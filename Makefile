# Two commands do all the set-up on a fresh machine with Python 3.11:
#   make run    create .venv, install repro (locked versions), run the main job (experiment=quadrotor_psi3)
#   make test   create .venv, install repro with the test extras (locked versions), run the tests
#   make mutants      apply small semantic mutations of src/ to copies of the tree and report survivors
#   make lock         regenerate requirements/lock.txt from pyproject.toml (every dependency, exact versions)
#   make test-latest  the tests against the newest releases of every dependency (a fresh .venv-latest)
PYTHON ?= python3.11
VENV   ?= .venv
BIN    := $(VENV)/bin
LOCK   ?= requirements/lock.txt
EXPERIMENT ?= quadrotor_psi3

.PHONY: run test mutants venv install install-test bench lock test-latest clean

# pip, setuptools and wheel at their locked versions (requirements/build.in), and the package built with
# them (--no-build-isolation): nothing of a fresh install is "the newest release of the day"
$(BIN)/python:
	$(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/python -m pip install -c $(LOCK) pip setuptools wheel

venv: $(BIN)/python

install: venv
	$(BIN)/python -m pip install --no-build-isolation -c $(LOCK) -e .

install-test: venv
	$(BIN)/python -m pip install --no-build-isolation -c $(LOCK) -e '.[test]'

run: install
	$(BIN)/python -m repro experiment=$(EXPERIMENT)

test: install-test
	$(BIN)/python -m pytest -q

# mutation check of the tests: each mutant of src/repro applied to a copy of the tree (issue 12)
mutants: install-test
	$(BIN)/python tests/mutants.py

bench: install
	$(BIN)/python benchmarks/bench_synthesis.py

# the lock: every dependency of the package and its test extras at exact versions, for Python 3.11
# and newer on every platform (uv's universal resolution; markers split where a release drops 3.11)
lock: venv
	$(BIN)/python -m pip install -q -c $(LOCK) uv
	$(BIN)/uv pip compile pyproject.toml requirements/build.in --extra test --extra slurm --universal --python-version 3.11 -o $(LOCK)

# the suite against the newest releases, outside the lock: a breaking upstream release shows here first
test-latest:
	rm -rf .venv-latest
	$(PYTHON) -m venv .venv-latest
	.venv-latest/bin/python -m pip install --upgrade pip
	.venv-latest/bin/python -m pip install --upgrade -e '.[test]'
	.venv-latest/bin/python -m pytest -q

clean:
	rm -rf $(VENV) .venv-latest outputs multirun build dist src/*.egg-info
