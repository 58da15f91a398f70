#!/usr/bin/env bash
# Store size against input size on the real volumes of ../shared/data, at the default options:
# one line per volume with the input's pixel bytes (voxels x source dtype size), the store's
# bytes (all levels, channels, the summary and the manifest), their ratio and the conversion's
# wall time. Several binaries are run side by side, volume by volume, for comparisons.
#
#   tools/bench/store_size.sh [DATA_DIR] [VOLCAST...]
#
# DATA_DIR defaults to $VOLCAST_DATA or ../shared/data, VOLCAST to build/release/volcast.
set -euo pipefail
data=${1:-${VOLCAST_DATA:-../shared/data}}
shift || true
binaries=("$@")
[ ${#binaries[@]} -gt 0 ] || binaries=(build/release/volcast)
scratch=$(mktemp -d)
trap 'rm -rf "$scratch"' EXIT

# name | convert arguments
volumes=(
  "ct_atcm_phantom_ge|$data/ct_atcm_phantom_ge"
  "mr_acr_phantom_siemens|$data/mr_acr_phantom_siemens"
  "dicom_12bit_dcmqa|$data/dicom_12bit_dcmqa --series 0"
  "raw_ct_chest_lidc2_vtkjs|$data/raw_ct_chest_lidc2_vtkjs/LIDC2.vti/data/b1ad142a1ebc80f957fcdc329e876d51.gz --dims 256x256x133 --dtype uint8 --spacing 1.40625,1.40625,2.5"
  "raw_ct_headsq_vtk|$data/raw_ct_headsq_vtk/headsq/quarter.nhdr"
  "raw_frogtissue_labels_vtk|$data/raw_frogtissue_labels_vtk/frogtissue.mhd"
  "raw_mr_head_vtk|$data/raw_mr_head_vtk/HeadMRVolume.mhd"
)

printf '%-26s %-14s %-7s %12s %12s %6s %8s  %s\n' volume dims dtype input_bytes store_bytes ratio seconds binary
for entry in "${volumes[@]}"; do
  name=${entry%%|*}
  args=${entry#*|}
  for bin in "${binaries[@]}"; do
    out="$scratch/$name.volcast"
    rm -rf "$out"
    start=$(date +%s.%N)
    # shellcheck disable=SC2086  # the arguments are words
    "$bin" convert $args -o "$out" -q --force
    end=$(date +%s.%N)
    store=$(du -sb "$out" | cut -f1)
    "$bin" info "$out" --json | python3 -c '
import json, sys
m = json.load(sys.stdin)
size = {"uint8": 1, "int8": 1, "uint16": 2, "int16": 2, "uint32": 4, "int32": 4, "float32": 4, "float64": 8}
name, store, seconds, binary = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
d = m["dims"]
pixels = d[0] * d[1] * d[2] * size[m["sourceDType"]]
print("%-26s %-14s %-7s %12d %12d %6.2f %8.2f  %s" % (name, "x".join(map(str, d)), m["sourceDType"],
      pixels, store, store / pixels, seconds, binary))' "$name" "$store" "$(echo "$end $start" | awk '{print $1 - $2}')" "$bin"
  done
done
