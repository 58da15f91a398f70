#!/usr/bin/env bash
# Installs the build tree BUILD into a scratch prefix, builds tests/consumer against it with
# find_package(volcast) and runs it: what another project that uses volcast does.
#   tests/consumer/run.sh BUILD SCRATCH
set -euo pipefail
build="$1"
scratch="$2"
here="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
rm -rf "$scratch"
cmake --install "$build" --prefix "$scratch/prefix" >/dev/null
cmake -S "$here" -B "$scratch/build" -G Ninja -DCMAKE_BUILD_TYPE=Release \
    -DCMAKE_PREFIX_PATH="$scratch/prefix" >/dev/null
cmake --build "$scratch/build" >/dev/null
"$scratch/build/consumer" "$scratch/run"
# The installed binary finds its library and image module relative to itself.
"$scratch/prefix/bin/volcast" render "$scratch/run/phantom.volcast" -o "$scratch/run/cli.png" -q \
    --width 64 --tf "$here/../../tools/tf/ct-bone.json"
test -s "$scratch/run/cli.png"
# The installed Python package finds the same library, from the prefix's site directory.
site=$(find "$scratch/prefix/lib" -maxdepth 3 -type d -name dist-packages | head -n 1)
PYTHONPATH="$site" /usr/bin/python3 -c "
import sys, volcast
image, stats = volcast.render(sys.argv[1], width=32, tf=sys.argv[2])
assert image.shape == (32, 32, 4) and image[..., 3].max() > 0, stats
" "$scratch/run/phantom.volcast" "$here/../../tools/tf/ct-bone.json"
