# The two commands: `make demo` and `make test`. Both install first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test bench clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,viz]'
	touch $(STAMP)

demo: install
	$(BIN)/python scripts/demo.py

test: install
	JAX_PLATFORMS=cpu $(BIN)/python -m pytest -q

bench: install
	$(BIN)/mjx-imitation bench --batch 32 --seconds 1 --json out/bench_cpu.json

clean:
	rm -rf $(VENV) build *.egg-info
