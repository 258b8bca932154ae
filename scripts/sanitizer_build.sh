# Sourced by scripts/sanitize.sh and scripts/fuzz.sh: the sanitizer settings both run
# under, and `build_sanitized [NINJA TARGETS]`, which configures build-sanitize/ (clang,
# AddressSanitizer + UndefinedBehaviorSanitizer, the fuzz targets) and builds it.
export OMP_WAIT_POLICY=PASSIVE   # libgomp reads it at load time (docs/performance.md, "Threads")
# tests/sanitize/*.supp name the libraries whose own findings are suppressed (LibTorch's
# leak on a damaged archive), never the project's code.
export ASAN_OPTIONS="detect_leaks=1:abort_on_error=1"
export LSAN_OPTIONS="suppressions=$PWD/tests/sanitize/lsan.supp:print_suppressions=0"
export UBSAN_OPTIONS="print_stacktrace=1:halt_on_error=1:suppressions=$PWD/tests/sanitize/ubsan.supp"

build_sanitized() {
  scripts/setup.sh --sanitizers --no-build  # clang and its sanitizer runtimes
  cmake -S . -B build-sanitize -G Ninja -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ \
    -DMS_FUZZ=ON > /dev/null
  ninja -C build-sanitize "$@"
}
