# SDAR: the two commands are `make demo` and `make test`; both set up on first use.
SHELL := /bin/bash
VENV := .venv
ENV := source install/local_setup.bash && export PATH=$(CURDIR)/$(VENV)/bin:$$PATH

.PHONY: setup test lint demo clean

setup:
	@tools/setup.sh

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

# Two workers, a test file's tests on one of them (module fixtures are built once).
test: setup lint
	@$(ENV) && python -m pytest -n 2 --dist loadfile

demo: setup
	@$(ENV) && python tools/demo.py

clean:
	rm -rf build install log out
