#!/usr/bin/env bash
# Builds the libFuzzer targets (CMake preset "fuzz": clang 14, ASan + UBSan) and runs each
# for a while on a seed corpus made at run time: the shared data's MetaImage, NRRD and NIfTI
# headers and DICOM files (whole, up to 1 MiB; the CSA header reader gets its inputs by
# mutation), TIFF files made with oiiotool, HDF5 files the HDF5 target writes itself, and the
# repository's JSON examples (the shared files are read, never copied into the repository).
# Crashing inputs land in build/fuzz/crashes/; each one found becomes a regression test in
# tests/unit/.
#   tools/fuzz.sh [SECONDS_PER_TARGET] [TARGET...]   (default 60 s, every target)
# FUZZ_PRESET=fuzz-memory builds without ASan (UBSan only), so that volcast's own operator new
# and its allocation ceiling around GDCM are in force: the run for allocations, not for memory
# errors. FUZZ_RSS_MB sets libFuzzer's memory limit (default 2048).
set -euo pipefail
seconds="${1:-60}"
shift || true
targets=("$@")
[ ${#targets[@]} -gt 0 ] || targets=(FuzzRawHeaders FuzzJson FuzzDicom FuzzTiff FuzzHdf5)
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
data="${VOLCAST_DATA:-$root/../shared/data}"

missing=()
for p in clang-14 libclang-rt-14-dev; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ((${#missing[@]})); then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  $sudo apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

cd "$root"
preset="${FUZZ_PRESET:-fuzz}"
cmake --preset "$preset" >/dev/null
cmake --build --preset "$preset"
out="$root/build/$preset"
rm -rf "$out/corpus"
mkdir -p "$out/corpus/raw" "$out/corpus/json" "$out/corpus/dicom" "$out/corpus/tiff" "$out/corpus/hdf5" "$out/crashes"

# Seeds: the first byte picks the format or reader (see tests/fuzz/*.cpp).
i=0
if [ -d "$data" ]; then
  while IFS= read -r -d '' f; do
    case "$f" in *.nrrd|*.nhdr) tag='\x01' ;; *.nii) tag='\x02' ;; *) tag='\x00' ;; esac
    { printf "$tag"; head -c 4096 "$f"; } > "$out/corpus/raw/seed$((i++))"
  done < <(find "$data" \( -name '*.mhd' -o -name '*.mha' -o -name '*.nhdr' -o -name '*.nrrd' \
                           -o -name '*.nii' \) -print0)
fi
if [ -d "$data" ]; then
  while IFS= read -r -d '' f; do
    [ "$(stat -c %s "$f")" -le 1048576 ] || continue
    { printf '\x00'; cat "$f"; } > "$out/corpus/dicom/seed$((i++))"
  done < <(find "$data" -name '*.dcm' -print0)
fi
# TIFF seeds, made with oiiotool: strips and tiles, 8/16-bit and float, LZW, multi-page.
t="$out/corpus/tiff"
oiiotool --pattern checker:width=4:height=4 24x20 1 -d uint16 -o "$t/u16.tif"
oiiotool --pattern constant:color=0.25 24x20 1 -d float --tile 16 16 -o "$t/tiled-float.tif"
oiiotool "$t/u16.tif" "$t/u16.tif" --siappend -o "$t/pages.tif"
oiiotool --pattern fill:top=0:bottom=1 24x20 1 -d uint8 --compression lzw -o "$t/lzw.tif"
oiiotool --pattern fill:top=0:bottom=1 24x20 1 -d int16 --compression zip -o "$t/zip.tif"
# HDF5 seeds, written by the target itself (see tests/fuzz/FuzzHdf5.cpp).
FUZZ_HDF5_SEEDS="$out/corpus/hdf5" "$out/tests/fuzz/FuzzHdf5"
for f in tools/tf/*.json; do { printf '\x00'; cat "$f"; } > "$out/corpus/json/tf-$(basename "$f")"; done
printf '\x01{"eye": [0, -500, 0], "target": [0, 0, 0], "up": [0, 0, 1], "fovYDeg": 30}' \
  > "$out/corpus/json/camera.json"
for m in $(find "$root" -path "$root/build" -prune -o -name manifest.json -print 2>/dev/null | head -3); do
  { printf '\x02'; cat "$m"; } > "$out/corpus/json/manifest-$((i++)).json"
done

# GDCM's and OpenJPEG's own leaks on corrupt streams (see the file) are not findings.
export LSAN_OPTIONS="suppressions=$root/tests/lsan.supp"
status=0
for target in "${targets[@]}"; do
  corpus="$out/corpus/raw"
  [ "$target" = FuzzJson ] && corpus="$out/corpus/json"
  [ "$target" = FuzzDicom ] && corpus="$out/corpus/dicom"
  [ "$target" = FuzzTiff ] && corpus="$out/corpus/tiff"
  # HDF5 mallocs what a damaged size in the file says and handles the failure (as it must in
  # the real build, where malloc returns null): ASan returns null too instead of aborting.
  asan="${ASAN_OPTIONS:-}"
  [ "$target" = FuzzHdf5 ] && corpus="$out/corpus/hdf5" && asan="allocator_may_return_null=1:$asan"
  echo "fuzz: $target for ${seconds}s ($(ls "$corpus" | wc -l) seeds)"
  ASAN_OPTIONS="$asan" "$out/tests/fuzz/$target" -max_total_time="$seconds" -timeout=10 -rss_limit_mb="${FUZZ_RSS_MB:-2048}" \
    -print_final_stats=1 -artifact_prefix="$out/crashes/$target-" "$corpus" \
    > "$out/$target.log" 2>&1 || status=1
  grep -E "^stat::number_of_executed_units|^#[0-9]+.*DONE|ERROR|SUMMARY" "$out/$target.log" | head -5 || true
done
exit "$status"
