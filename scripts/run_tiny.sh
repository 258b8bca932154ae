#!/usr/bin/env bash
# Command (1) of the README: install, build, and run the main job on the embedded
# default config (configs/tiny.yaml: synthetic data, every stage sized for 2 CPU cores).
# Extra arguments are passed to every config-driven command (e.g. --set seed=7).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
export OMP_WAIT_POLICY=PASSIVE   # libgomp reads it at load time (docs/performance.md, "Threads")
ms=build/motionstream

run_dir=$($ms config "$@" --get run_dir)
data_root=$($ms config "$@" --get data.root)
seed=$($ms config "$@" --get seed)
mkdir -p "$run_dir"

echo "== 1. synthetic dataset -> $data_root"
$ms synth --out "$data_root" --clips "${MS_SYNTH_CLIPS:-1600}" --sequences "${MS_SYNTH_SEQUENCES:-60}" --seed "$seed"
echo "== 2. check it"
$ms data check --root "$data_root"
echo "== 3. pack it -> $run_dir/synthetic.h5"
$ms data pack --root "$data_root" --out "$run_dir/synthetic.h5"
echo "== 4. train the causal RVQ-VAE tokenizer (from the packed file; --resume continues a killed run)"
$ms train tokenizer --resume "$@" --set data.root="$run_dir/synthetic.h5"
for stage in mask residual length; do
  echo "== 5. train the $stage stage on the tokenizer's tokens (cached in $run_dir/tokens)"
  $ms train $stage --resume "$@" --set data.root="$run_dir/synthetic.h5"
done
echo "== 6. generate: 'a person walks forward then turns around' -> $run_dir/generated/walk.npy"
$ms generate "$@" --text "a person walks forward then turns around" --seconds 4 --seed "$seed" \
  --out "$run_dir/generated/walk.npy"
echo "== 7. train the text-motion evaluator on the same data"
$ms train evaluator --resume "$@" --set data.root="$run_dir/synthetic.h5"
echo "== 8. tokenizer reconstruction on the test split (MPJPE, feature error, FID)"
$ms eval reconstruction "$@" --set data.root="$run_dir/synthetic.h5"
echo "== 9. text-to-motion protocol (FID, R-precision, MM-Dist, Diversity, MultiModality with CIs)"
$ms eval t2m "$@" --set data.root="$run_dir/synthetic.h5"
echo "== 10. composition protocol, HumanML3D-style (FlowMDM): compositions of test clips as one stream each"
$ms eval compositions "$@" --set data.root="$run_dir/synthetic.h5" --out "$run_dir/eval/compositions.json"
$ms eval composition "$@" --set data.root="$run_dir/synthetic.h5" --set eval.compositions="$run_dir/eval/compositions.json"
echo "== 11. stream a story of instructions -> $run_dir/stream/motion.html"
$ms stream "$@" --prompts experiments/prompts/story.txt --out "$run_dir/stream"
echo "== done: $run_dir (open $run_dir/stream/motion.html in a browser)"
