# Two entry points for a fresh machine: `make reproduce` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
# torch is pinned before the project so pip takes the CPU wheel on disk instead of a CUDA build.
TORCH_PIN ?= torch==2.13.0

$(BIN)/activate:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# Installs are stamped, so that a second `make test` needs no network; a changed pyproject.toml installs again.
$(VENV)/.installed: $(BIN)/activate pyproject.toml
	$(BIN)/pip install -q $(TORCH_PIN)
	$(BIN)/pip install -q -e .
	touch $@

$(VENV)/.installed-test: $(BIN)/activate pyproject.toml
	$(BIN)/pip install -q $(TORCH_PIN)
	$(BIN)/pip install -q -e '.[test]'
	touch $@

.PHONY: install install-test reproduce test lint
install: $(VENV)/.installed

install-test: $(VENV)/.installed-test

# fetch ALFRED only where sl3 finds no data directory (`sl3 data where` exits 1)
reproduce: install
	$(BIN)/sl3 data where > /dev/null || $(BIN)/sl3 data fetch
	HF_HUB_OFFLINE=1 $(BIN)/sl3 reproduce --preset quick --jobs 2 --out runs/reproduce-quick

test: install-test
	HF_HUB_OFFLINE=1 $(BIN)/python -m pytest

lint: install-test
	$(BIN)/ruff check src tests benchmarks
