#!/usr/bin/env bash
# First-image render time of several volcast binaries on the same stores, alternated run by run
# (a shared machine drifts): `volcast render` at its defaults with --stats, one line per run
# with the total and I/O milliseconds, the bytes read and the wall time of the process.
#
#   tools/bench/render_side_by_side.sh RUNS STORE... -- VOLCAST...
set -euo pipefail
runs=$1
shift
stores=()
while [ $# -gt 0 ] && [ "$1" != "--" ]; do stores+=("$1"); shift; done
shift
binaries=("$@")
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT
printf '%-4s %-28s %-40s %9s %8s %12s %8s\n' run store binary total_ms io_ms bytes_read wall_s
for run in $(seq "$runs"); do
  for store in "${stores[@]}"; do
    for bin in "${binaries[@]}"; do
      start=$(date +%s.%N)
      "$bin" render "$store" -o "$scratch/i.exr" --stats "$scratch/s.json" --force -q
      end=$(date +%s.%N)
      python3 - "$scratch/s.json" "$run" "$store" "$bin" "$start" "$end" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
ms = s["ms"]
print(f'{sys.argv[2]:<4} {sys.argv[3][-28:]:<28} {sys.argv[4][-40:]:<40} {ms["total"]:9.0f} '
      f'{ms.get("io", float("nan")):8.0f} {s["bytesRead"]:12d} {float(sys.argv[6]) - float(sys.argv[5]):8.2f}')
PY
    done
  done
done
