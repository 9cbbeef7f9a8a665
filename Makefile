PY := .venv/bin/python

.PHONY: setup test

setup:
	./scripts/setup.sh

# Set-up first (idempotent), then the whole suite.
test: setup
	$(PY) -m pytest -q
