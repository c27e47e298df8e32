#!/usr/bin/env bash
# Set up and run the tests on a fresh machine: the system packages the tests need
# (scripts/system-packages.sh), a virtual environment with the project and its test extras, then
# the quality gates (ruff, mypy) and the test suite. README.md shows this command; .ci/run calls it.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/system-packages.sh
python3 -m venv .venv
.venv/bin/pip install -q -e '.[test]'
# quality gates: lint, formatting and types of the package (configured in pyproject.toml)
.venv/bin/ruff check src
.venv/bin/ruff format --check src
.venv/bin/python -m mypy
# the suite on two processes; a test file's tests stay together (its fixtures start servers)
.venv/bin/python -m pytest -q -n 2 --dist loadfile "$@"
