#!/usr/bin/env bash
# libFuzzer on one parser of outside input, or all of them in turn:
#   scripts/fuzz.sh TARGET|all [SECONDS] [--no-build]    (default 600 s per target)
# Targets: tests/fuzz/<TARGET>_fuzz.cpp (npy, caption_line, babel_json, config, prompts,
# bvh, pickle, packed, checkpoint). Builds build-sanitize/ (scripts/sanitizer_build.sh),
# starts from the committed corpus tests/fuzz/corpus/TARGET and merges back into it the
# inputs that reached new code. A finding stops the run: libFuzzer writes the input as
# build-sanitize/fuzz/TARGET/crash-* (or leak-, timeout-, oom-); reproduce it with
# `build-sanitize/fuzz_TARGET FILE`, fix it, and commit it as
# tests/fuzz/corpus/TARGET/regression-NAME: tests/fuzz_corpus_test.cpp runs every input
# of the corpora. --no-build runs what build-sanitize/ holds, so several targets can
# fuzz side by side from one build.
set -euo pipefail
cd "$(dirname "$0")/.."
target=${1:?usage: scripts/fuzz.sh TARGET|all [SECONDS] [--no-build]}
seconds=${2:-600}
build=1
[ "${3:-}" = --no-build ] && build=0
source scripts/sanitizer_build.sh
targets=()
if [ "$target" = all ]; then
  for f in tests/fuzz/*_fuzz.cpp; do n=$(basename "$f" _fuzz.cpp); targets+=("$n"); done
else
  [ -f "tests/fuzz/${target}_fuzz.cpp" ] || { echo "fuzz.sh: no target '$target' (tests/fuzz/${target}_fuzz.cpp)" >&2; exit 2; }
  targets=("$target")
fi
((build)) && build_sanitized $(printf 'fuzz_%s ' "${targets[@]}")
export ASAN_OPTIONS="$ASAN_OPTIONS:detect_leaks=0"  # a leak per input is found by the sanitized tests; here it slows every run
status=0
for t in "${targets[@]}"; do
  corpus=tests/fuzz/corpus/$t
  work=build-sanitize/fuzz/$t
  mkdir -p "$corpus" "$work/new"
  echo "fuzz.sh: $t for $seconds s"
  # -rss_limit_mb: an input that makes the parser allocate past it is a finding (an
  # unbounded allocation); -timeout: one that takes longer than 10 s is a hang.
  ( cd "$work" && exec "$OLDPWD/build-sanitize/fuzz_$t" -max_total_time="$seconds" -rss_limit_mb=2048 \
      -timeout=10 -max_len=65536 -print_final_stats=1 new "$OLDPWD/$corpus" ) 2>&1 | tail -n 40 || status=1
  build-sanitize/fuzz_"$t" -merge=1 "$corpus" "$work/new" > /dev/null 2>&1 || true
  rm -rf "$work/new"
done
exit "$status"
