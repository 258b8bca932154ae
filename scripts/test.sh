#!/usr/bin/env bash
# Command (2) of the README: install, build, run the whole test suite (both labels,
# `unit` and `integration`). Arguments go to ctest, e.g. `scripts/test.sh -L unit`.
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
scripts/setup.sh
built=$(date +%s)
export OMP_WAIT_POLICY=PASSIVE
status=0
ctest --test-dir build --output-on-failure -j 2 "$@" || status=$?
finished=$(date +%s)
echo "test.sh: setup and build $((built - start)) s, tests $((finished - built)) s"
exit "$status"
