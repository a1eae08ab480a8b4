#!/usr/bin/env bash
# Build the wheel, install it into a fresh python3.11 venv, start `corridor serve` from an empty
# folder, list scene1-3 and plan one (tests/test_deploy_wheel.py; prints the timings). Every
# dependency is installed from the registry into that venv (CORRIDOR_WHEEL_FULL=1): ~11 min.
set -euo pipefail
cd "$(dirname "$0")/.."
CORRIDOR_WHEEL_FULL=1 exec .venv/bin/python -m pytest tests/test_deploy_wheel.py -q -s -p no:cacheprovider "$@"
