#!/usr/bin/env bash
# A soak of the streaming engine: N instructions (default 10,000) through `stream` from a
# pipe, on the embedded tiny config at random weights (the work per instruction is the
# trained model's; the motion is noise). Records the resident memory of the process when
# instruction 100, 1,000 and N finish and the latency to the first frame around them
# (median and 95th percentile of the 100 instructions up to each), and writes a Markdown
# table:   scripts/soak_stream.sh [N] [OUT.md] [extra stream options...]
# Needs a built binary (scripts/setup.sh); the stream's files go to a scratch folder.
set -euo pipefail
cd "$(dirname "$0")/.."
ms=${MOTIONSTREAM:-$PWD/build/motionstream}
n=${1:-10000}
out=${2:-soak_stream.md}
shift $(( $# < 2 ? $# : 2 ))
export OMP_WAIT_POLICY=PASSIVE
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
mkfifo "$work/in" "$work/lines"

"$ms" stream --random-weights --prompts - --out "$work/out" "$@" < "$work/in" > "$work/lines" 2> "$work/stderr" &
pid=$!
# The instructions, cycling through a few, written as fast as the pipe takes them.
texts=("a person walks forward | 1.5" "then turns around and waves | 1.5" "sits down slowly | 2" "jumps on the spot | 1")
# The pipe stays open until the last instruction's memory is read, so the process is
# still streaming then.
{
  for ((i = 0; i < n; ++i)); do echo "${texts[i % ${#texts[@]}]}"; done
  while [ ! -e "$work/sampled" ]; do sleep 0.1; done
} > "$work/in" &

rss_kib() { awk '/^VmRSS/ {print $2}' "/proc/$pid/status"; }
# Median and 95th percentile of the first-frame latencies (ms) in $work/window.
percentiles() { sort -g "$work/window" | awk '{v[NR] = $1} END {printf "%.1f | %.1f", 1000 * v[int((NR + 1) / 2)], 1000 * v[int(NR * 0.95 + 0.5)]}'; }
{
  echo "# Streaming soak: $n instructions through \`stream\` from a pipe"
  echo
  echo "Embedded tiny config, random weights, $(nproc) cores; $(date -u +%Y-%m-%d)."
  echo
  echo "| instructions | resident memory (MiB) | first frame p50 (ms) | first frame p95 (ms) |"
  echo "|---|---|---|---|"
} > "$out"
count=0
: > "$work/window"
while IFS= read -r line; do
  case "$line" in
    segment*) ;;
    wrote*) printf '\nAt the end: %s\n' "${line#wrote $work/out/}" >> "$out"; continue ;;
    *) echo "$line"; continue ;;
  esac
  count=$((count + 1))
  echo "$line" | sed -n 's/.*first frame *\([0-9.]*\) s.*/\1/p' >> "$work/window"
  tail -n 100 "$work/window" > "$work/window.tmp" && mv "$work/window.tmp" "$work/window"
  if [ "$count" -eq 100 ] || [ "$count" -eq 1000 ] || [ "$count" -eq "$n" ]; then
    echo "| $count | $(( $(rss_kib) / 1024 )) | $(percentiles) |" | tee -a "$out"
    [ "$count" -eq "$n" ] && touch "$work/sampled"
  fi
done < "$work/lines"
wait "$pid" || { cat "$work/stderr" >&2; exit 1; }
echo "Files: $(cd "$work/out" && du -h --apparent-size motion.npy joints.npy motion.bvh motion.html | awk '{printf "%s %s, ", $2, $1}' | sed 's/, $//')." >> "$out"
echo "soak_stream.sh: wrote $out"
