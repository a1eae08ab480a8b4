#!/usr/bin/env bash
# The whole test suite, as the README's second command and CI run it: every test but the real-PX4
# ones on three workers (-n 3 here; pyproject's addopts: --dist loadgroup, -n 2 for other runs: the
# default run's tests wait for servers, vehicles and browsers, and two workers left the two cores
# idle a third of it), then the px4 group in one
# process of its own. PX4 SIH runs in real time; inside the parallel run (alone on the machine by
# tests/conftest.py's room) a Ctrl-C flight still lost its simulated baro and magnetometer once,
# and once (session 11) in the group run by itself, PX4 SIH's hp_default work queue stopped at arming
# (baro, compass and battery data with it) and PX4 failsafe-landed: the flight then ends with
# LandedEarly (flight/client.py) and fails its test rather than reporting a completed mission.
# Without CORRIDOR_PX4_SITL the px4 group skips. Extra arguments go to both runs.
set -uo pipefail
cd "$(dirname "$0")/.."
.venv/bin/python -m pytest -m "not px4" -n 3 "$@"
main=$?
.venv/bin/python -m pytest -m px4 -n 0 "$@"
px4=$?
echo "tests: without the px4 group exit $main, the px4 group exit $px4"
[ "$main" -eq 0 ] && [ "$px4" -eq 0 ]
