# Two commands on a fresh machine: `make demo` and `make test`. Both install system deps first.
SHELL := /bin/bash
CARGO ?= cargo
DEMO_OUT ?= out/demo
# Mesa's Vulkan loader complains on stderr without a runtime dir (headless machines, CI).
ifeq ($(XDG_RUNTIME_DIR),)
export XDG_RUNTIME_DIR := $(shell d=/tmp/nekton-xdg-$$(id -u); mkdir -p $$d && chmod 700 $$d && echo $$d)
endif

.PHONY: deps build build-full demo demo-rerun test fmt clippy unit fuzz

deps:
	@bash scripts/install-deps.sh

# What the demo needs: generate, run, eval (no rerun SDK, no Zenoh; they add ~720 crates' worth of
# minutes to a cold build).
build: deps
	$(CARGO) build --release --locked

# Everything: also `nekton view` and `nekton run --rerun` (rerun recordings), `nekton node` and
# `nekton run --transport zenoh` (one process per robot).
build-full: deps
	$(CARGO) build --release --locked --features rerun,zenoh

# Generates datasets/demo.toml (three AUVs) with images, runs the pipeline, evaluates, prints the report path.
demo: build
	./target/release/nekton demo --out $(DEMO_OUT)

# The demo with its rerun recording ($(DEMO_OUT)/demo.rrd), from the full build.
demo-rerun: build-full
	./target/release/nekton demo --out $(DEMO_OUT)

test: deps fmt clippy unit

fmt:
	$(CARGO) fmt --all -- --check

clippy:
	$(CARGO) clippy --workspace --all-targets --all-features --locked -- -D warnings

unit:
	@if $(CARGO) nextest --version > /dev/null 2>&1; then \
		$(CARGO) nextest run --workspace --all-features --locked --no-fail-fast; \
	else \
		$(CARGO) test --workspace --all-features --locked --no-fail-fast; \
	fi

# Fuzzing on stable Rust: each reader of outside input (crates/dataset/tests/fuzz.rs) for
# FUZZ_SECONDS seconds, and the packet decoder (crates/merge/src/wire.rs) on FUZZ_CASES random
# packets. `make test` runs a fixed slice of both.
FUZZ_SECONDS ?= 60
FUZZ_CASES ?= 200000
fuzz: deps
	NEKTON_FUZZ_SECONDS=$(FUZZ_SECONDS) $(CARGO) test --release -p nekton-dataset --test fuzz -- --nocapture --test-threads 1
	PROPTEST_CASES=$(FUZZ_CASES) $(CARGO) test --release -p nekton-merge --lib random_bytes_never_panic -- --nocapture
