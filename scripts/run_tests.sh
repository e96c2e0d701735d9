#!/usr/bin/env bash
# Every test: pytest (Python, integration over Zenoh, the real data) and ctest (the C++ cores).
# Both always run; the exit code is non-zero if either failed, and pytest's "no tests collected"
# (exit code 5) counts as a failure.
set -uo pipefail
cd "$(dirname "$0")/.."
.venv/bin/python -m pytest "$@"
py=$?
ctest --test-dir build/py --output-on-failure --no-tests=error
cc=$?
echo "pytest exit $py, ctest exit $cc"
[[ $py == 0 && $cc == 0 ]]
