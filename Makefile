# The two set-up commands of the README. Both create .venv and install into it; the demo
# needs only the package, the tests add the dev tools.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
OUT ?= demo_out

.PHONY: install demo test lint

$(BIN)/text2pos: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# torch is pinned in pyproject (torch==2.13.0) so that pip takes the CPU build on this disk.
	$(BIN)/pip install -q -e .
	touch $(BIN)/text2pos

$(VENV)/.dev: $(BIN)/text2pos
	$(BIN)/pip install -q -e ".[dev]"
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
