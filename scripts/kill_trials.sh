#!/usr/bin/env bash
# kill -9 at random moments during training, then --resume, for every stage:
#   scripts/kill_trials.sh [TRIALS] [OUT.md]      (default 20 trials, kill_trials.md)
# On the embedded tiny config and a small synthetic dataset, each trial starts a stage,
# kills it with SIGKILL at a random moment of its run, resumes it to the end and checks
# that
#   - every resume starts from a checkpoint that loads (the trainer refuses any other),
#   - the finished run is the uninterrupted run: the same loss at every logged step
#     (resuming is exact: the data order and every random draw follow from the step),
# and records how many steps each kill lost (the steps logged after the checkpoint the
# resume started from). Writes a Markdown table. Needs a built binary (scripts/setup.sh).
set -euo pipefail
cd "$(dirname "$0")/.."
ms=${MOTIONSTREAM:-$PWD/build/motionstream}
trials=${1:-20}
out=${2:-kill_trials.md}
export OMP_WAIT_POLICY=PASSIVE
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT

steps=40
every=5
"$ms" synth --out "$work/synthetic" --clips 60 --sequences 0 --seed 3 > /dev/null
common=(--set data.root="$work/synthetic")
options() {  # the stage's run length, checkpoint and log periods
  local s="train.$1"
  echo --set $s.steps=$steps --set $s.checkpoint_every=$every --set $s.log_every=1 --set $s.validate_every=20 \
    --set $s.warmup_steps=2
}
# The tokenizer every transformer-side run reads.
"$ms" train tokenizer --run-dir "$work/base" "${common[@]}" $(options tokenizer) > /dev/null 2>&1

# A run directory; for the transformer-side stages, with the shared tokenizer in it.
link_tokenizer() {
  mkdir -p "$1"
  [ "$stage" = tokenizer ] || ln -s "$work/base/tokenizer" "$1/tokenizer"
}
# "step loss" of every train line of a metrics log.
losses() { sed -n 's/.*"loss":\([^,]*\),.*"split":"train".*"step":\([0-9]*\).*/\2 \1/p' "$1"; }

{
  echo "# kill -9 trials"
  echo
  echo "$(date -u +%Y-%m-%d), commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown): $trials trials per stage,"
  echo "$steps steps, a checkpoint every $every; each trial killed (SIGKILL) at a random moment between 20 % and"
  echo "95 % of an uninterrupted run's time, then resumed with --resume to the end."
  echo
  echo "| stage | trials | killed while running | finished equal to the uninterrupted run | lost steps (max) |"
  echo "|---|---|---|---|---|"
} > "$out"

for stage in tokenizer mask residual length evaluator; do
  reference="$work/reference_$stage"
  link_tokenizer "$reference"
  started=$(date +%s%N)
  "$ms" train $stage --run-dir "$reference" "${common[@]}" $(options $stage) > /dev/null 2>&1
  duration_ms=$(( ($(date +%s%N) - started) / 1000000 ))
  kills=0 equal=0 lost_max=0
  for trial in $(seq 1 "$trials"); do
    run="$work/trial_${stage}_$trial"
    link_tokenizer "$run"
    "$ms" train $stage --run-dir "$run" "${common[@]}" $(options $stage) > "$run/log" 2>&1 &
    pid=$!
    # A moment between 20 % and 95 % of an uninterrupted run (start-up included).
    sleep "$(awk -v d=$duration_ms -v r=$RANDOM 'BEGIN { printf "%.3f", d * (0.2 + 0.75 * r / 32768) / 1000 }')"
    if kill -9 $pid 2> /dev/null; then
      kills=$((kills + 1))
      wait $pid 2> /dev/null || true
      logged=$(losses "$run/$stage/metrics.jsonl" 2> /dev/null | tail -1 | cut -d' ' -f1 || true)
      newest=$(ls "$run/$stage/checkpoints" 2> /dev/null | sed -n 's/^step_0*\([0-9][0-9]*\)\.pt$/\1/p' | sort -n | tail -1 || true)
      lost=$(( ${logged:-0} - ${newest:-0} ))
      [ $lost -gt $lost_max ] && lost_max=$lost
      # The resume loads the newest checkpoint and refuses an unreadable one.
      "$ms" train $stage --resume --run-dir "$run" "${common[@]}" $(options $stage) > "$run/log" 2>&1 ||
        { echo "kill_trials: $stage trial $trial: the resume failed:"; tail -5 "$run/log"; exit 1; } >&2
    else
      wait $pid
    fi
    if diff <(losses "$reference/$stage/metrics.jsonl") <(losses "$run/$stage/metrics.jsonl") > /dev/null; then
      equal=$((equal + 1))
    else
      echo "kill_trials: $stage trial $trial differs from the uninterrupted run" >&2
    fi
  done
  echo "kill_trials: $stage: $kills kills, $equal of $trials equal" >&2
  echo "| $stage | $trials | $kills | $equal | $lost_max |" >> "$out"
done
echo "kill_trials: wrote $out" >&2
