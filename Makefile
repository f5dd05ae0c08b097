# rovtune: the two commands are `make demo` and `make test`; everything else is a helper.
SHELL := /bin/bash
VENV  := .venv
PY    := $(VENV)/bin/python
STAMP := $(VENV)/.deps-installed
export CARGO_TERM_COLOR := never

.PHONY: demo test build wheel venv test-rust test-python lint bench clean

$(STAMP): pyproject.toml
	python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "maturin>=1.7,<2"
	$(PY) -m pip install -q -r requirements-dev.txt
	touch $(STAMP)

venv: $(STAMP)

# Build the extension in release mode and install it (editable) into .venv.
# Then keep only the extension just built in envs/rovtune: one of another ABI tag left by an
# older build would shadow it (CPython prefers _core.cpython-3XY-*.so over _core.abi3.so).
build: $(STAMP)
	VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(VENV))/bin:$$PATH $(VENV)/bin/maturin develop --release -q
	@cd envs/rovtune && new=$$(ls -t _core*.so | head -n 1) && for f in _core*.so; do \
	  if [ "$$f" != "$$new" ]; then echo "removing stale extension envs/rovtune/$$f"; rm -f "$$f"; fi; done

# The wheel users install (dist/rovtune-VERSION-cp310-abi3-PLATFORM.whl: one for every
# CPython >= 3.10, shipped models and hyperparameters inside; docs/install.md). Same cargo
# profile and features as `build`, so after `build` it only re-packs (no compile).
wheel: build
	rm -f dist/rovtune-*.whl
	VIRTUAL_ENV=$(abspath $(VENV)) PATH=$(abspath $(VENV))/bin:$$PATH $(VENV)/bin/maturin build --release -q -i $(PY) -o dist

demo: build
	$(VENV)/bin/rovtune demo --out results

test-rust:
	cargo test --release -p rovtune-core
	cargo clippy --release --workspace --all-targets -- -D warnings

# ROVTUNE_WHEEL_DIR: tests/test_wheel.py installs the wheel from there and fails (not skips)
# when it is missing.
test-python: build wheel
	ROVTUNE_WHEEL_DIR=$(abspath dist) $(PY) -m pytest -q

# wheel right after build: cargo clippy (test-rust) re-runs pyo3's build script with another
# environment, after which maturin would compile pyo3 and the binding again.
test: build wheel test-rust test-python

lint:
	cargo clippy --release --workspace --all-targets -- -D warnings

bench: build
	cargo bench -p rovtune-core
	$(VENV)/bin/rovtune bench --out results/bench

clean:
	rm -rf target $(VENV) results dist
