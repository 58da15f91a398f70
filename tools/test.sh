#!/usr/bin/env bash
# The README's test command: set up (install + build) and run the whole test suite.
#   tools/test.sh [PRESET]     PRESET: release (default), ci (warnings as errors), asan
set -euo pipefail
preset="${1:-release}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/tools/setup.sh" "$preset"
cd "$root"
ctest --preset "$preset" -j2
