#!/usr/bin/env bash
# Command (2) of the README: install, build, run the whole test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export OMP_WAIT_POLICY=PASSIVE
ctest --test-dir build --output-on-failure -j 2 "$@"
