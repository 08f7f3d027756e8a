# Two commands on a fresh machine: `make demo` and `make test`. Both install system deps first.
SHELL := /bin/bash
CARGO ?= cargo
DEMO_OUT ?= out/demo
# Mesa's Vulkan loader complains on stderr without a runtime dir (headless machines, CI).
ifeq ($(XDG_RUNTIME_DIR),)
export XDG_RUNTIME_DIR := $(shell d=/tmp/nekton-xdg-$$(id -u); mkdir -p $$d && chmod 700 $$d && echo $$d)
endif

.PHONY: deps build demo test fmt clippy unit

deps:
	@bash scripts/install-deps.sh

# `--features rerun,zenoh`: `nekton view` and `nekton run --rerun` (rerun recordings), `nekton
# node` and `nekton run --transport zenoh` (one process per robot); a plain
# `cargo build --release` leaves the rerun SDK and Zenoh out and builds minutes faster.
build: deps
	$(CARGO) build --release --locked --features rerun,zenoh

# Generates datasets/demo.toml (three AUVs) with images, runs the pipeline, evaluates, prints the report path.
demo: build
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
