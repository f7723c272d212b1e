# The set-up commands of the README. Both create .venv and install into it from the lock
# files under requirements/ (exact versions and hashes); the demo needs only the package,
# the tests add the dev tools. `make lock` rewrites the lock files from pyproject.toml.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
OUT ?= demo_out
# --no-build-isolation: the build backend (setuptools) comes from the lock too
PIP_LOCKED = $(BIN)/pip install -q --require-hashes --no-deps
LOCK_FLAGS = -q --strip-extras --generate-hashes --allow-unsafe --all-build-deps \
	--no-emit-index-url --no-emit-find-links

.PHONY: install demo test lint lock

$(BIN)/text2pos: pyproject.toml requirements/base.txt
	$(PY) -m venv $(VENV)
	# --no-compile: the demo imports a small part of what it installs; Python compiles that
	# part when it first imports it (a minute less of install on 2 cores)
	$(PIP_LOCKED) --no-compile -r requirements/base.txt
	$(BIN)/pip install -q --no-deps --no-build-isolation -e .
	touch $(BIN)/text2pos

$(VENV)/.dev: $(BIN)/text2pos requirements/dev.txt
	$(PIP_LOCKED) -r requirements/dev.txt
	# the tests start many processes: compile once what the demo's install left uncompiled
	# (torch ships one test file of Python 3.12 syntax, hence -x)
	$(BIN)/python -m compileall -q -j 0 -x 'py312_' $(VENV)/lib > /dev/null
	touch $(VENV)/.dev

install: $(BIN)/text2pos

demo: install
	$(BIN)/text2pos demo --out $(OUT)

test: $(VENV)/.dev
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports
	$(BIN)/python -m pytest

lint: $(VENV)/.dev
	$(BIN)/ruff check --fix .
	$(BIN)/ruff format .

# The dev lock first; the base lock takes its versions, so that both agree.
lock: $(VENV)/.dev
	$(BIN)/pip-compile $(LOCK_FLAGS) --extra dev -o requirements/dev.txt pyproject.toml
	$(BIN)/pip-compile $(LOCK_FLAGS) -c requirements/dev.txt -o requirements/base.txt pyproject.toml
