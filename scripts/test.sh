#!/usr/bin/env bash
# Set up and run the tests on a fresh machine: the system packages the tests need
# (scripts/system-packages.sh), a virtual environment with the project and its test extras, then
# the test suite. README.md shows this command; .ci/run calls it.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/system-packages.sh
python3 -m venv .venv
.venv/bin/pip install -q -e '.[test]'
.venv/bin/python -m pytest -q "$@"
