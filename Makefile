# Two entry points for a fresh machine (see README): `make demo` and `make test`.
VENV ?= .venv
PY := $(VENV)/bin/python
PYTHON ?= python3
HOST ?= 127.0.0.1
PORT ?= 8000
VISER_PORT ?= 8080

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[all,dev]'
	touch $@

install: $(VENV)/.installed

demo: $(VENV)/.installed
	$(VENV)/bin/gaitlib build --preset quick --out out/quick.h5 --workers 2 --reuse
	$(VENV)/bin/gaitlib info out/quick.h5
	$(VENV)/bin/gaitlib serve out/quick.h5 --host $(HOST) --port $(PORT) --viser-port $(VISER_PORT)

test: $(VENV)/.installed
	$(PY) -m pytest -q

test-slow: $(VENV)/.installed
	$(PY) -m pytest -q -m slow

bench: $(VENV)/.installed
	$(PY) -m gaitlib.generator.bench --repeats 3

bench-server: $(VENV)/.installed
	$(VENV)/bin/gaitlib build --preset quick --out out/quick.h5 --workers 2 --reuse
	$(PY) -m gaitlib.server.bench out/quick.h5 --repeats 3

lint: $(VENV)/.installed
	$(VENV)/bin/ruff check .

.PHONY: install demo test test-slow bench bench-server lint
