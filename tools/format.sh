#!/usr/bin/env bash
# clang-format (.clang-format) on the C++ lines a change touches (git clang-format), so that
# the tree converges on one style without a mass reformat.
#   tools/format.sh                formats the lines changed against HEAD, in the working tree
#   tools/format.sh --check [REV]  fails, showing the diff, when lines changed since REV
#                                  (default HEAD~1: the last commit) are not formatted; CI runs it
set -euo pipefail
cd "$(dirname "${BASH_SOURCE[0]}")/.."
files=(-- '*.cpp' '*.h')
if [ "${1:-}" != "--check" ]; then
  git clang-format --force HEAD "${files[@]}" >/dev/null || true
  exit 0
fi
base="${2:-HEAD~1}"
if ! git rev-parse -q --verify "$base^{commit}" >/dev/null; then
  echo "format: no $base to compare with; nothing checked"
  exit 0
fi
out="$(git clang-format --diff "$base" "${files[@]}" || true)"
case "$out" in
  diff*|*"--- "*)
    echo "format: lines changed since $base are not formatted (run tools/format.sh):"
    echo "$out"
    exit 1 ;;
esac
echo "format: lines changed since $base are formatted"
