#!/usr/bin/env bash
# Runs the benchmark suite on this machine and writes one Markdown report:
#   scripts/bench_report.sh [OUT.md] [THREADS] [PRECISION]
#                               (default bench_report.md, 2 threads, float32; or bfloat16)
# Training steps of every stage (`bench train`) for the tiny and the paper configs on a
# synthetic dataset, streaming latency (`bench stream`) and data loading (`bench data`).
# The paper-size transformers use a frozen text encoder of CLIP's widths in place of CLIP
# when models/clip holds no weights. Needs a built binary (scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
ms=${MOTIONSTREAM:-build/motionstream}
out=${1:-bench_report.md}
threads=${2:-2}
precision=${3:-float32}
export OMP_WAIT_POLICY=PASSIVE   # libgomp reads it at load time (README "Threads")
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

source scripts/lib/bench_json.sh

echo "bench_report: synthetic data in $work" >&2
"$ms" synth --out "$work/synthetic" --clips 200 --sequences 0 --seed 3 > /dev/null
paper="--config configs/humanml3d/paper.yaml"
[ -f models/clip/ViT-B-32.pt ] || paper="$paper --set text.encoder=small --set text.merges= --set text.clip_weights=
  --set text.trainable=false --set text.width=512 --set text.embed_dim=512"

{
  echo "# motionstream benchmarks"
  echo
  echo "$(date -u +%Y-%m-%d), commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown), $(nproc) cores,"
  echo "$(sed -n 's/^model name\s*: //p' /proc/cpuinfo | head -1), $threads threads, precision $precision."
  echo
  echo "## Training steps (\`bench train\`)"
  echo
  echo "| config | stage | batch | s/step (mean) | s/step (p50) | compute bound (s) | p50 / bound | frames/s | peak memory (MB) |"
  echo "|---|---|---|---|---|---|---|---|---|"
} > "$out"

for size in tiny paper; do
  config=""
  steps=5
  # 8 paper steps, 2 of them warm-up: a step's time follows its batch's sequence lengths.
  if [ $size = paper ]; then config=$paper; steps=8; fi
  run="$work/run_$size"
  # The transformer stages read a trained tokenizer from the run directory: one step is enough.
  "$ms" train tokenizer $config --run-dir "$run" --set data.root="$work/synthetic" --set threads="$threads" \
    --set train.tokenizer.steps=1 --set train.tokenizer.validate_every=0 > /dev/null 2>&1
  for stage in tokenizer mask residual length evaluator; do
    batch=()
    [ $size = paper ] && [ $stage != tokenizer ] && batch=(--set "train.$stage.batch_size=64")
    echo "bench_report: $size $stage" >&2
    "$ms" bench train --stage $stage $config --run-dir "$run" --set data.root="$work/synthetic" \
      --set threads="$threads" --set precision="$precision" "${batch[@]}" --steps $steps --warmup $(( steps / 4 )) --json "$work/$size-$stage.json" > /dev/null 2>&1
    j="$work/$size-$stage.json"
    echo "| $size | $stage | $(field "$j" batch_size) | $(field "$j" seconds_per_step) | $(field "$j" seconds_per_step_p50) | $(field "$j" compute_bound_s) | $(field "$j" p50_over_bound) | $(field "$j" frames_per_s) | $(field "$j" peak_resident_mb) |" >> "$out"
  done
done

echo "bench_report: stream" >&2
"$ms" bench stream --instructions 100 --set threads=1 --set precision="$precision" --blas-threads 1 --json "$work/stream_1.json" > /dev/null 2>&1
"$ms" bench stream --instructions 100 --set threads="$threads" --set precision="$precision" --json "$work/stream_$threads.json" > /dev/null 2>&1
echo "bench_report: eval" >&2
# 640 motions without MultiModality: the protocol's rate and its compute bound in minutes;
# the whole protocol (4,384 motions + 3,000 for MultiModality, 20 times) takes hours on a CPU.
"$ms" bench eval --motions 640 --repeats 1 --set eval.mm_samples=0 --set threads="$threads" --set precision="$precision" --json "$work/eval.json" > /dev/null 2>&1
echo "bench_report: data" >&2
"$ms" bench data --clips 2000 --json "$work/data.json" > /dev/null 2>&1
{
  echo
  echo "## Streaming (\`bench stream\`, paper-size models, random weights, 100 instructions of 3 s)"
  echo
  echo "| threads | latency p50 | p95 | compute bound | p50 / bound | product and attention kernels alone (p50) | kernels / bound | last 9 / first 9 (medians) | real-time factor | matmul GFLOP/s |"
  echo "|---|---|---|---|---|---|---|---|---|---|"
  for t in $(printf "%s\n" 1 "$threads" | sort -un); do
    j="$work/stream_$t.json"
    echo "| $t | $(field "$j" latency_p50_s) s | $(field "$j" latency_p95_s) s | $(field "$j" compute_bound_s) s | $(field "$j" p50_over_bound) | $(field "$j" kernels_p50_s) s | $(field "$j" kernels_over_bound) | $(field "$j" latency_last_over_first) | $(field "$j" realtime_factor) | $(field "$j" matmul_gflops_per_s) |"
  done
  j="$work/eval.json"
  echo
  echo "## Text-to-motion protocol (\`bench eval --motions 640 --repeats 1\`, no MultiModality, paper-size models, random weights)"
  echo
  echo "| motions | seconds | motions/s | evaluator (float32) | generation | GFLOP a motion | compute bound of generation | generation / bound | time / bound |"
  echo "|---|---|---|---|---|---|---|---|---|"
  echo "| $(field "$j" motions_generated) | $(field "$j" protocol_s) | $(field "$j" motions_per_s) | $(field "$j" evaluator_s) s | $(field "$j" generation_s) s | $(field "$j" gflop_per_motion) | $(field "$j" compute_bound_s) s | $(field "$j" generation_over_bound) | $(field "$j" protocol_over_bound) |"
  echo
  echo "## Data loading (\`bench data --clips 2000\`)"
  echo
  echo '```json'
  cat "$work/data.json"
  echo '```'
} >> "$out"
echo "bench_report: wrote $out" >&2
