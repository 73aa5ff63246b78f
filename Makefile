# The two set-up commands are `make demo` and `make test` (see README).
.PHONY: demo test dev rust-test py-test lint fmt bench

# ruff from the project's virtual environment (pip install -e '.[test]'), else from PATH.
RUFF := $(if $(wildcard .venv/bin/ruff),.venv/bin/ruff,ruff)

demo:            ## install, then run the main job on its default (the emulator)
	bash scripts/demo.sh

test:            ## install, then run every test (cargo + pytest)
	bash scripts/test.sh

dev:             ## rebuild the native module into .venv (release), serialised by a lock
	flock $${TMPDIR:-/tmp}/psg-build.lock env VIRTUAL_ENV=$(CURDIR)/.venv PATH=$(CURDIR)/.venv/bin:$$PATH maturin develop --release --quiet

rust-test:
	cargo test --workspace --exclude psg_py --release

py-test:
	.venv/bin/python -m pytest -q

lint:            ## clippy and rustfmt for Rust, ruff (lint + format check) for Python
	cargo clippy --workspace --all-targets -- -D warnings
	cargo fmt --all --check
	$(RUFF) check python tests
	$(RUFF) format --check python tests

fmt:             ## rewrite Rust and Python in the house format
	cargo fmt --all
	$(RUFF) check --fix python tests
	$(RUFF) format python tests
