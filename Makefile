# The two commands: `make demo` and `make test`. Both install first.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install demo test test-slow bench clean

install: $(STAMP)

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e '.[test,viz,render]'
	@# headless OpenGL for `mjx-imitation render` (EGL from Mesa or a GPU driver, or OSMesa)
	@if ldconfig -p 2>/dev/null | grep -q -e libOSMesa -e libEGL_mesa -e libEGL_nvidia; then :; \
	elif [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	  echo 'installing libosmesa6 (headless OpenGL for mjx-imitation render)'; \
	  apt-get install -y -qq libosmesa6 >/dev/null 2>&1 || { apt-get update -qq >/dev/null && \
	  apt-get install -y -qq libosmesa6 >/dev/null; } || echo 'could not install libosmesa6'; \
	else echo 'note: no headless OpenGL library; mjx-imitation render needs one: apt-get install -y libosmesa6 (as root)'; fi
	touch $(STAMP)

demo: install
	$(BIN)/python scripts/demo.py

# Two pytest workers (CI has two cores). A test file stays on one worker, so its module fixtures are
# built once; the files are handed out in the order tests/conftest.py gives them (longest first).
TEST_WORKERS ?= 2
PYTEST := JAX_PLATFORMS=cpu $(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder

test: install
	$(PYTEST) -m "not slow"

# The tests marked slow (several processes compiling the same sweep: minutes on 2 cores).
test-slow: install
	$(PYTEST) -m slow

bench: install
	$(BIN)/mjx-imitation bench --batch 128 --seconds 1 --json out/bench_cpu.json

clean:
	rm -rf $(VENV) build *.egg-info
