# rovtune: the two commands are `make demo` and `make test`; everything else is a helper.
SHELL := /bin/bash
VENV  := .venv
PY    := $(VENV)/bin/python
STAMP := $(VENV)/.deps-installed
export CARGO_TERM_COLOR := never

.PHONY: demo test build venv test-rust test-python lint bench clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "maturin>=1.7,<2"
	$(PY) -m pip install -q -r requirements-dev.txt
	touch $(STAMP)

venv: $(STAMP)

# Build the extension in release mode and install it (editable) into .venv.
build: $(STAMP)
	VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(VENV))/bin:$$PATH $(VENV)/bin/maturin develop --release -q

demo: build
	$(VENV)/bin/rovtune demo --out results

test-rust:
	cargo test --release -p rovtune-core
	cargo clippy --release --workspace --all-targets -- -D warnings

test-python: build
	$(PY) -m pytest -q

test: build test-rust test-python

lint:
	cargo clippy --release --workspace --all-targets -- -D warnings

bench: build
	cargo bench -p rovtune-core
	$(VENV)/bin/rovtune bench --out results/bench

clean:
	rm -rf target $(VENV) results
