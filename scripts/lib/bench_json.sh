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
