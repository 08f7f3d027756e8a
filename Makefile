# Two commands on a fresh machine: `make demo` and `make test`. Both install system deps first.
SHELL := /bin/bash
CARGO ?= cargo
DEMO_OUT ?= out/demo

.PHONY: deps build demo test fmt clippy unit

deps:
	@bash scripts/install-deps.sh

build: deps
	$(CARGO) build --release --locked

# Runs what exists of the pipeline on datasets/tiny.toml.
demo: build
	./target/release/nekton validate datasets/tiny.toml > /dev/null
	@echo "demo: datasets/tiny.toml is valid (generate/run/eval land with their issues)"

test: deps fmt clippy unit

fmt:
	$(CARGO) fmt --all -- --check

clippy:
	$(CARGO) clippy --workspace --all-targets --locked -- -D warnings

unit:
	@if $(CARGO) nextest --version > /dev/null 2>&1; then \
		$(CARGO) nextest run --workspace --locked --no-fail-fast; \
	else \
		$(CARGO) test --workspace --locked --no-fail-fast; \
	fi
