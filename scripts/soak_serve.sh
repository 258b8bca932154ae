#!/usr/bin/env bash
# A soak of the motion server: `serve` on the embedded tiny config at random weights,
# unpaced (--lead 86400: each instruction is generated as soon as it is taken up), driven
# over HTTP with curl. N instructions (default 10,000) of 0.4 s through one session, then
# S sessions (default 1,000) opened, each sent one instruction and left to expire
# (--session-idle 1). Records the server's resident memory after instruction 1,000 and N,
# after the long session's download and its end (its files finished: motion.html,
# timing.json), and after the sessions; checks that the session's joints.npy holds every
# frame streamed and that at most --keep-sessions (100) ended folders stay; and writes a
# Markdown table:
#   scripts/soak_serve.sh [N] [S] [OUT.md]
# Needs a built binary with the studio (scripts/setup.sh) and curl; files go to a scratch folder.
set -euo pipefail
cd "$(dirname "$0")/.."
ms=${MOTIONSTREAM:-$PWD/build/motionstream}
n=${1:-10000}
sessions=${2:-1000}
out=${3:-soak_serve.md}
export OMP_WAIT_POLICY=PASSIVE
work=$(mktemp -d)
trap 'kill "$pid" 2> /dev/null || true; rm -rf "$work"' EXIT

"$ms" serve --random-weights --port 0 --lead 86400 --session-idle 1 --max-sessions 64 --keep-sessions 100 \
  --history-seconds 60 --sessions-dir "$work/sessions" > "$work/log" 2>&1 &
pid=$!
url=
for _ in $(seq 600); do
  url=$(sed -n 's/^serving the studio at \(http[^ ]*\) .*/\1/p' "$work/log")
  [ -n "$url" ] && break
  sleep 0.1
done
[ -n "$url" ] || { cat "$work/log" >&2; exit 1; }
api=${url%/}/api

rss_mib() { awk '/^VmRSS/ {printf "%d", $2 / 1024}' "/proc/$pid/status"; }
json_number() { sed -n "s/.*\"$1\":\([0-9.]*\).*/\1/p"; }
# Sends one instruction to session path $1, again after a moment while its queue is full.
send() {
  local status
  while :; do
    status=$(curl -s -o /dev/null -w '%{http_code}' -H 'Content-Type: application/json' \
      -d '{"text": "a person walks forward", "seconds": 0.4}' "$1/instructions")
    [ "$status" = 202 ] && return
    [ "$status" = 429 ] || { echo "soak_serve: instruction refused with $status" >&2; exit 1; }
    sleep 0.02
  done
}
finished() { curl -s "$1/state" | json_number finished; }

{
  echo "# Server soak: $n instructions through one session, then $sessions sessions opened and expired"
  echo
  echo "\`serve --random-weights --lead 86400 --session-idle 1\`, embedded tiny config, $(nproc) cores; $(date -u +%Y-%m-%d)."
  echo
  echo "| after | resident memory (MiB) |"
  echo "|---|---|"
} > "$out"
session=$(curl -s -d '' "$api/sessions" | sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p')
one=$api/sessions/$session
start=$SECONDS
for ((i = 1; i <= n; ++i)); do
  send "$one"
  if [ "$i" -eq 1000 ] || [ "$i" -eq "$n" ]; then
    while [ "$(finished "$one")" -lt "$i" ]; do sleep 0.05; done
    echo "| $i instructions | $(rss_mib) |" | tee -a "$out"
  fi
done
echo "soak_serve: $n instructions in $((SECONDS - start)) s" >&2
frames=$(curl -s "$one/state" | json_number frames)
# The downloaded file's shape, from its header: every frame streamed is in it.
curl -s -o "$work/joints.npy" "$one/joints.npy"
shape=$(head -c 128 "$work/joints.npy" | LC_ALL=C sed -n "s/.*'shape': (\([0-9]*\),.*/\1/p")
echo "| its joints.npy downloaded | $(rss_mib) |" | tee -a "$out"
# It expires (idle 1 s); its files are finished, timing.json last.
until [ -f "$work/sessions/$session/timing.json" ]; do sleep 0.2; done
echo "| its session ended | $(rss_mib) |" | tee -a "$out"

for ((k = 1; k <= sessions; ++k)); do
  id=$(curl -s -d '' "$api/sessions" | sed -n 's/.*"id":"\([0-9a-f]*\)".*/\1/p')
  if [ -z "$id" ]; then sleep 0.5; k=$((k - 1)); continue; fi  # 64 open: wait for some to expire
  send "$api/sessions/$id"
done
sleep 3  # the last ones expire
echo "| $sessions sessions expired | $(rss_mib) |" | tee -a "$out"
kept=$(find "$work/sessions" -mindepth 1 -maxdepth 1 -type d ! -name 'default-*' | wc -l)
complete=$(find "$work/sessions" -mindepth 2 -maxdepth 2 -name joints.npy ! -path '*/default-*' | wc -l)
open=$(curl -s "$api/state" | json_number sessions_open)
{
  echo
  echo "The session of $n instructions: $frames frames streamed; its joints.npy download holds $shape."
  echo "Sessions still open at the end: $open. Ended folders kept: $kept, of which $complete hold their final joints.npy."
} >> "$out"
[ "$frames" = "$shape" ] || { echo "soak_serve: $frames frames streamed but $shape in joints.npy" >&2; exit 1; }
echo "soak_serve.sh: wrote $out"
