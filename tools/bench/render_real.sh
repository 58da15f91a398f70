#!/usr/bin/env bash
# The renderer at its default settings on the real scans of ../shared/data, against VTK 9's
# fixed-point and GPU mappers in the same run: each scan converted with `volcast convert`'s
# defaults, then `volcast bench render STORE --tf TF --vtk` with that scan's 1D data TF
# (tools/bench/tf/; VTK's mappers take no other kind), Phong-shaded and unshaded, at each image
# size. Tables go to stdout, the JSON of every run to OUT.json.
#
#   tools/bench/render_real.sh [OUT] [SIZES] [REPEAT]
#     OUT     results prefix (default: tools/bench/results/render-real)
#     SIZES   image edges (default "512 1024")
#     REPEAT  later frames timed per renderer (default 5)
# Needs python3-vtk9, xvfb and xauth for the VTK rows (tools/setup.sh does not install them).
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
out="${1:-$root/tools/bench/results/render-real}"
sizes="${2:-512 1024}"
repeat="${3:-5}"
data="${VOLCAST_DATA:-$root/../shared/data}"
volcast="${VOLCAST:-$root/build/ci/volcast}"
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT

convert() {
  local name=$1
  shift
  "$volcast" convert "$@" -q -o "$scratch/$name.volcast"
}
convert headsq "$data/raw_ct_headsq_vtk/headsq/quarter.nhdr"
convert mrhead "$data/raw_mr_head_vtk/HeadMRVolume.mhd"
convert lidc2 "$data/raw_ct_chest_lidc2_vtkjs/LIDC2.vti/data/b1ad142a1ebc80f957fcdc329e876d51.gz" \
  --dims 256x256x133 --dtype uint8 --spacing 1.40625,1.40625,2.5
convert atcm "$data/ct_atcm_phantom_ge"

# Each TF as given (Phong) and without shading.
for tf in "$root"/tools/bench/tf/*.json; do
  name=$(basename "$tf" .json)
  cp "$tf" "$scratch/$name-phong.json"
  python3 - "$tf" "$scratch/$name-unshaded.json" <<'PY'
import json, sys
tf = json.load(open(sys.argv[1]))
tf["shading"] = {"model": "none"}
json.dump(tf, open(sys.argv[2], "w"), indent=1)
PY
done

"$volcast" --version
echo "[" > "$out.json"
first=1
for size in $sizes; do
  for shading in unshaded phong; do
    for name in headsq mrhead lidc2 atcm; do
      echo "== $name $shading ${size}^2"
      "$volcast" bench render "$scratch/$name.volcast" --tf "$scratch/$name-$shading.json" \
        --width "$size" --repeat "$repeat" --vtk --json > "$scratch/run.txt"
      sed -n '/^\[/q;p' "$scratch/run.txt"
      [ $first -eq 1 ] || echo "," >> "$out.json"
      first=0
      python3 - "$scratch/run.txt" "$name" "$shading" >> "$out.json" <<'PY'
import json, sys
text = open(sys.argv[1]).read()
rows = json.loads(text[text.index("\n[") + 1:])
for r in rows:
    r["scan"], r["shading"] = sys.argv[2], sys.argv[3]
print(",\n".join(json.dumps(r, indent=1) for r in rows))
PY
    done
  done
done
echo "]" >> "$out.json"
