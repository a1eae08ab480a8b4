#!/usr/bin/env bash
# One-step set-up on a fresh Debian 12 / Python 3.11 machine: system libraries open3d needs,
# a virtual environment in .venv, and the project with its test and peers extras. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

# open3d's wheel links against libusb, libgomp, libGL and libEGL; a minimal Debian lacks them
# (docker/Dockerfile installs the same RUNTIME_PACKAGES; tests/test_deploy_docker.py checks).
# chromium: the browser tests (Playwright drives Debian's build; its own browser download is not used).
RUNTIME_PACKAGES=(libusb-1.0-0 libgomp1 libgl1 libegl1 libglib2.0-0)
TEST_PACKAGES=(chromium)
SYSTEM_PACKAGES=("${RUNTIME_PACKAGES[@]}" "${TEST_PACKAGES[@]}")
missing=()
for pkg in "${SYSTEM_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$pkg" 2>/dev/null | grep -q "install ok installed" || missing+=("$pkg")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing system packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3
"$PY" -c 'import sys; assert sys.version_info[:2] == (3, 11), f"Python 3.11 needed, found {sys.version}"'
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --upgrade pip
.venv/bin/python -m pip install -q -e ".[test,peers,ray]"  # the tests also run the peers (corridor bench --peers) and the Ray backend
# the planner's numba kernels into numba's cache (the __pycache__ folders beside the sources), so
# the first plan after an install does not spend ~26 CPU-s compiling them (planner/precompile.py)
.venv/bin/python -m planner.precompile
echo "setup: done (.venv ready; run .venv/bin/corridor --help)"
