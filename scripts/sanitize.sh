#!/usr/bin/env bash
# The whole test suite built with AddressSanitizer and UndefinedBehaviorSanitizer (clang,
# RelWithDebInfo, build-sanitize/) and run: any finding aborts the process that made it,
# so its test fails. Arguments go to ctest, e.g. `scripts/sanitize.sh -L unit`.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/sanitizer_build.sh
build_sanitized
ctest --test-dir build-sanitize --output-on-failure -j 2 "$@"
