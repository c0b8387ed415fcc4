# Two commands for a new user: `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
STAMP_DEV := $(VENV)/.installed-dev
export MUJOCO_GL ?= egl
export HF_HUB_OFFLINE := 1
export TRANSFORMERS_OFFLINE := 1

.PHONY: demo test venv clean bench system-deps

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q -U pip setuptools wheel

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e .
	touch $@

$(STAMP_DEV): pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e '.[dev,physics,ray]'
	touch $(STAMP) $@

venv: $(STAMP)

demo: $(STAMP)
	$(BIN)/hoigen run --scene examples/living_room.json \
	  --instruction "I want to do yoga in front of the TV" --out runs/demo

# Chromium (viewer test) and Mesa EGL (MuJoCo renderer): installed with apt when missing.
system-deps:
	@tools/system-deps

test: $(STAMP_DEV) system-deps
	$(BIN)/python -m pytest

bench: $(STAMP_DEV)
	@for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

clean:
	rm -rf $(VENV) runs build *.egg-info src/*.egg-info
