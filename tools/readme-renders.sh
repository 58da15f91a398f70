#!/usr/bin/env bash
# Regenerates the README's renders (tools/images/) from the built-in phantom; each line below is
# the exact command behind one image. Usage: tools/readme-renders.sh [BUILD_DIR]
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
v="${1:-$root/build/release}/volcast"
out="$root/tools/images"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT
mkdir -p "$out"
"$v" convert synthetic:shepp-logan:128 -o "$work/p.volcast" --store-gradient -q
"$v" convert synthetic:shepp-logan:128 -o "$work/p27.volcast" --store-gradient --gradient cd27 -q
view=(--width 256 --azimuth 30 --elevation 15 --background 0,0,0,1 --jitter --force -q)
tf="$root/tools/tf"
# Paper Fig. 2: the four gradient estimators with Phong shading.
"$v" render "$work/p.volcast" -o "$out/fig2a-precomputed-cd6.png" --tf "$tf/ct-bone.json" --gradient precomputed-cd6 "${view[@]}"
"$v" render "$work/p27.volcast" -o "$out/fig2b-precomputed-cd27.png" --tf "$tf/ct-bone.json" --gradient precomputed-cd27 "${view[@]}"
"$v" render "$work/p.volcast" -o "$out/fig2c-dynamic-cd6.png" --tf "$tf/ct-bone.json" --gradient dynamic-cd6 "${view[@]}"
"$v" render "$work/p.volcast" -o "$out/fig2d-spherical.png" --tf "$tf/ct-bone.json" --gradient spherical --sphere-samples 32 "${view[@]}"
# Paper Fig. 3: a 1D data TF against a 1D gradient-magnitude TF.
"$v" render "$work/p.volcast" -o "$out/fig3a-data.png" --tf "$tf/ct-bone.json" "${view[@]}"
"$v" render "$work/p.volcast" -o "$out/fig3b-gradient.png" --tf "$tf/ct-gradient.json" "${view[@]}"
# Paper Fig. 4: surfaces from a thresholded TF (gradient below 250 HU, data above).
"$v" render "$work/p.volcast" -o "$out/fig4b-thresholded.png" --tf "$tf/ct-skin-bone-thresholded.json" "${view[@]}"
# Paper Fig. 5: the 2D weighted TF.
"$v" render "$work/p.volcast" -o "$out/fig5-2d-weighted.png" --tf "$tf/ct-brain-2d.json" "${view[@]}"
