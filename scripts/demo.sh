#!/usr/bin/env bash
# The main job (make demo): the whole system on the simulated robot.
set -euo pipefail
cd "$(dirname "$0")/.."
exec .venv/bin/mmr demo "$@"
