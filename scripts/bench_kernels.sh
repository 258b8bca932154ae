#!/usr/bin/env bash
# One row of the per-platform kernel table: the same benchmarks with one binary, so that
# builds with and without a kernel (-DMS_ONEDNN=OFF), or on another LibTorch, compare.
#   scripts/bench_kernels.sh LABEL [OUT.md] [THREADS]   (binary: $MOTIONSTREAM or build/motionstream)
# Appends to OUT.md (default kernel_table.md; the header first when it is new): streaming
# latency p50 (`bench stream`, paper-size models at random weights, 30 instructions) in
# bfloat16, where the CPU kernels run, and in float32; training s/step p50 (`bench train`,
# tiny config) of the tokenizer and the mask transformer; and what the binary was built with.
set -euo pipefail
cd "$(dirname "$0")/.."
label=${1:?usage: scripts/bench_kernels.sh LABEL [OUT.md] [THREADS]}
out=${2:-kernel_table.md}
threads=${3:-2}
ms=${MOTIONSTREAM:-build/motionstream}
export OMP_WAIT_POLICY=PASSIVE
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
source scripts/lib/bench_json.sh

for precision in bfloat16 float32; do
  echo "bench_kernels: $label stream $precision" >&2
  "$ms" bench stream --instructions 30 --set threads="$threads" --set precision=$precision \
    --json "$work/stream_$precision.json" > /dev/null
done
"$ms" synth --out "$work/synthetic" --clips 200 --sequences 0 --seed 3 > /dev/null
# The mask transformer's stage reads a trained tokenizer from the run directory: one step.
"$ms" train tokenizer --run-dir "$work/run" --set data.root="$work/synthetic" --set threads="$threads" \
  --set train.tokenizer.steps=1 --set train.tokenizer.validate_every=0 > /dev/null 2>&1
for stage in tokenizer mask; do
  echo "bench_kernels: $label train $stage" >&2
  "$ms" bench train --stage $stage --run-dir "$work/run" --set data.root="$work/synthetic" --set threads="$threads" \
    --steps 6 --warmup 2 --json "$work/train_$stage.json" > /dev/null 2>&1
done

build() { sed -n "s/^    \"$1\": \([^,]*\),\{0,1\}$/\1/p" "$work/stream_bfloat16.json" | tr -d '"'; }
if [ ! -f "$out" ]; then
  {
    echo "# CPU kernels per platform"
    echo
    echo "Written by \`scripts/bench_kernels.sh\` (one row a build) from $(date -u +%Y-%m-%d), commit"
    echo "$(git rev-parse --short HEAD 2>/dev/null || echo unknown), $(nproc) cores, $(sed -n 's/^model name\s*: //p' /proc/cpuinfo | head -1),"
    echo "$threads threads. Streaming: \`bench stream\`, paper-size models at random weights, 30 instructions of 3 s."
    echo "Training: \`bench train\`, tiny config, 6 steps after 2."
    echo
    echo "| build | LibTorch | oneDNN kernels | few-row kernels | stream p50 bfloat16 (s) | stream p50 float32 (s) | tokenizer step p50 (s) | mask step p50 (s) |"
    echo "|---|---|---|---|---|---|---|---|"
  } > "$out"
fi
echo "| $label | $(build libtorch) | $(build onednn_kernels) | $(build few_row_kernels) | $(field "$work/stream_bfloat16.json" latency_p50_s) | $(field "$work/stream_float32.json" latency_p50_s) | $(field "$work/train_tokenizer.json" seconds_per_step_p50) | $(field "$work/train_mask.json" seconds_per_step_p50) |" >> "$out"
echo "bench_kernels: $label appended to $out" >&2
