# The two quick-start commands (README): `make demo` runs the main job, `make test` every test.
# Both run scripts/setup.sh first: idempotent, about a second when nothing changed.
.PHONY: demo test setup paper lint
SHELL := /bin/bash

setup:
	@bash scripts/setup.sh

demo: setup
	@bash scripts/demo.sh

paper: setup
	@bash scripts/demo.sh --paper

lint: setup
	.venv/bin/ruff check .
	.venv/bin/mypy

test: setup lint
	.venv/bin/python -m pytest
