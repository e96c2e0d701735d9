# The two commands of the README: `make demo` (the whole system on the simulated robot) and
# `make test` (every test). Each installs what is missing first (scripts/setup.sh).
.PHONY: demo test setup setup-test bench lint

demo: setup
	scripts/demo.sh

test: setup-test
	scripts/run_tests.sh

setup:
	scripts/setup.sh

setup-test:
	scripts/setup.sh --test

bench: setup-test
	.venv/bin/python -m benchmarks

lint: setup-test
	.venv/bin/ruff check .
