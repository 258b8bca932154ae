#!/usr/bin/env bash
# Installs what motionstream needs from Debian packages (only what is missing) and
# builds it into build/. Safe to run again. Needs root (or sudo) the first time.
#   --sanitizers   also clang and its sanitizer and libFuzzer runtimes (scripts/sanitize.sh,
#                  scripts/fuzz.sh)
#   --no-build     packages only
set -euo pipefail
cd "$(dirname "$0")/.."
sanitizers=0
build=1
for arg in "$@"; do
  case "$arg" in
    --sanitizers) sanitizers=1 ;;
    --no-build) build=0 ;;
    *) echo "setup.sh: unknown option '$arg' (--sanitizers, --no-build)" >&2; exit 2 ;;
  esac
done

packages=(
  cmake ninja-build g++ ccache pkg-config
  libtorch-dev libgloo-dev libopenblas0-openmp    # LibTorch 1.13 (CPU), c10d headers, BLAS on OpenMP's threads (found by RPATH)
  libdnnl-dev                                     # oneDNN, LibTorch's own: inference products on weights packed once
  libeigen3-dev libyaml-cpp-dev libcxxopts-dev libhdf5-dev nlohmann-json3-dev
  libspdlog-dev libfmt-dev zlib1g-dev libgtest-dev
  libre2-dev libutf8proc-dev                      # CLIP tokenizer: Unicode regex classes, case and NFC
  libprotobuf-dev                                 # TensorBoard event files (protobuf records)
  libzip-dev                                      # .npz archives: AMASS sequences, SMPL-H body models
  libjemalloc-dev                                 # malloc that keeps freed pages: no page faults per step
  libcpp-httplib-dev                              # the studio's HTTP server (serve)
  chromium                                        # the browser tests of the pages and figures
)
command -v npm > /dev/null || packages+=(nodejs npm)  # runs playwright-core, which drives chromium
((sanitizers)) && packages+=(clang libclang-rt-dev)
sudo_cmd=()
[ "$(id -u)" -eq 0 ] || sudo_cmd=(sudo)
missing=()
for p in "${packages[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  echo "setup: installing ${missing[*]}"
  "${sudo_cmd[@]}" apt-get update -qq
  DEBIAN_FRONTEND=noninteractive "${sudo_cmd[@]}" apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

# playwright-core from npm, pinned by tests/browser/package-lock.json.
[ -d tests/browser/node_modules/playwright-core ] || npm ci --prefix tests/browser --no-audit --no-fund --silent

((build)) || exit 0
# An official LibTorch (e.g. a CUDA build) is used instead when Torch_DIR is set.
cmake_args=(-S . -B build -G Ninja -DCMAKE_BUILD_TYPE=Release)
[ -n "${Torch_DIR:-}" ] && cmake_args+=(-DTorch_DIR="$Torch_DIR")
cmake "${cmake_args[@]}" >/dev/null
ninja -C build
