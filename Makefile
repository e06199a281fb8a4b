# incusreg — set-up, demo, tests. Everything is installed into .venv/ and target/.
SHELL := /bin/bash
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
BIN := target/release/incusreg
STAMPS := .stamps
RUST_SOURCES := $(shell find crates python/src -name '*.rs' 2>/dev/null) $(wildcard crates/*/assets/*) Cargo.toml Cargo.lock $(wildcard crates/*/Cargo.toml) python/Cargo.toml python/pyproject.toml
MODELS := $(wildcard models/*.onnx)

.PHONY: setup setup-browser demo test test-rust test-python bench lint lint-python fmt clean fuzz

setup: $(STAMPS)/venv $(BIN) $(STAMPS)/python-package

$(STAMPS)/venv: requirements.txt requirements-lock.txt
	@mkdir -p $(STAMPS)
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt -c requirements-lock.txt
	@touch $@

$(BIN): $(RUST_SOURCES) $(MODELS)
	cargo build --release --locked -p incusreg-cli
	@touch $@

$(STAMPS)/python-package: $(STAMPS)/venv $(RUST_SOURCES)
	cd python && VIRTUAL_ENV=$(CURDIR)/$(VENV) ../$(VENV)/bin/maturin develop --release --locked --quiet
	@touch $@

# Debian's headless Chromium + chromedriver for tests/test_annotate_browser.py (apt-get; idempotent).
setup-browser:
	bash tests/browser/install.sh

demo: setup
	$(BIN) demo --out demo

test: setup test-rust test-python

# The pyo3 extension is tested through pytest (it is built by maturin, not as a Rust test binary).
test-rust:
	cargo test --release --locked --workspace --exclude incusreg-py

test-python: setup
	$(PY) -m pytest -q tests

bench: setup
	cargo bench --workspace --exclude incusreg-py

# Coverage-guided fuzzing (cargo-fuzz, nightly; docs/reliability.md): builds the seed corpora from
# ../shared and models/, then runs each target for FUZZ_SECONDS or FUZZ_RUNS executions, whichever
# comes first (-1: no run limit), one after the other; issue 32's bar is
# `make fuzz FUZZ_SECONDS=3600 FUZZ_RUNS=1000000`. A crash,
# hang (-timeout, s) or memory blow-up (-rss_limit_mb) stops it with the input in
# fuzz/artifacts/TARGET/; keep that input under the crate's tests/fuzz_regressions/TARGET/.
FUZZ_SECONDS ?= 60
FUZZ_RUNS ?= -1
FUZZ_TARGETS ?= obj ply vanderbilt stl vtk camera_json pose_json pose_text atlas_map model_meta
FUZZ_FLAGS ?= -timeout=10 -rss_limit_mb=2048 -max_len=16384
fuzz: $(STAMPS)/venv
	rm -rf fuzz/seeds && $(PY) fuzz/make_seeds.py fuzz/seeds
	cargo +nightly fuzz build
	@for t in $(FUZZ_TARGETS); do \
		mkdir -p fuzz/corpus/$$t; \
		echo "== $$t ($(FUZZ_SECONDS) s or $(FUZZ_RUNS) runs)"; \
		cargo +nightly fuzz run $$t fuzz/corpus/$$t fuzz/seeds/$$t -- \
			-max_total_time=$(FUZZ_SECONDS) -runs=$(FUZZ_RUNS) $(FUZZ_FLAGS) -print_final_stats=1 || exit 1; \
	done

lint:
	cargo fmt --all -- --check
	cargo clippy --workspace --all-targets --locked -- -D warnings

# The Python package, its tests, the benchmarks and the docs' scripts (rules in ruff.toml).
lint-python: $(STAMPS)/venv
	$(VENV)/bin/ruff check python tests benchmarks docs

fmt:
	cargo fmt --all

clean:
	cargo clean
	rm -rf $(VENV) $(STAMPS)
