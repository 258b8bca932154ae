# Sourced by the benchmark scripts. field FILE KEY: a number of the binary's pretty-printed
# JSON (one top-level "key": value per line): whole from 100 up, else 3 significant digits;
# "-" for 0 (a stage that counts no frames).
field() {
  local value
  value=$(sed -n "s/^  \"$2\": \([^,]*\),\{0,1\}$/\1/p" "$1")
  if [ "$value" = 0.0 ] || [ "$value" = 0 ]; then echo "-"
  elif awk "BEGIN { exit !($value >= 100) }"; then printf "%.0f" "$value"
  else printf "%.3g" "$value"; fi
}

# serve_rows FILE: a table row per entry of `bench serve`'s "by_sessions" (each entry's
# keys one per line, in the binary's sorted order).
serve_rows() {
  awk '
    /^  "by_sessions": \[/ { inside = 1; next }
    inside && /^  \]/ { inside = 0 }
    inside && /^      "/ { key = $1; gsub(/[":]/, "", key); value = $2; gsub(/,/, "", value); v[key] = value }
    inside && /^    }/ {
      printf "| %s | %s | %.3g | %.3g | %s | %s |\n", v["sessions"], v["instructions"], v["latency_p50_s"],
             v["latency_p95_s"], v["underruns"], (v["realtime"] == "true" ? "yes" : "no")
    }' "$1"
}
