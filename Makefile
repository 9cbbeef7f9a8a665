PY := .venv/bin/python

.PHONY: setup test

setup:
	./scripts/setup.sh

# Set-up first (idempotent), then the whole suite on two workers (pytest-xdist; the tests of the
# smoke reproduction share one, tests/conftest.py); the slowest fifteen are listed, to keep the suite near 10 min.
test: setup
	$(PY) -m pytest -q -n 2 --dist loadgroup --durations=15
