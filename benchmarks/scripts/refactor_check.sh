#!/usr/bin/env bash
# A refactor never changes results silently: play the same seeded rounds with the code of a
# reference commit and with the working tree, on this machine and install, and compare their
# records bit for bit (times and machine left out) with benchmarks.compare_runs. Every method,
# pile and packed, mixed materials, small images and few NeRF steps so that it takes minutes.
#   bash benchmarks/scripts/refactor_check.sh <reference commit> [<out dir>]
set -euo pipefail
cd "$(dirname "$0")/../.."
REF="${1:?give the reference commit}"
OUT="${2:-runs/refactor_check}"
ARGS=(--methods rgbd-single rgbd-fused gt-depth rgbgrasp instant-ngp --scenes pile packed
  --materials mixed --rounds 2 --image-size 120 160 --nerf-steps 60 --workers 1)
export OMP_NUM_THREADS=1  # one thread in both runs: the same floating-point reductions
tree="$(mktemp -d)/reference"
git worktree add -q --detach "$tree" "$REF"
trap 'git worktree remove --force "$tree"' EXIT
mkdir -p "$OUT"
(cd "$tree" && PYTHONPATH="$tree" python -m benchmarks.clutter_removal "${ARGS[@]}" \
  --out "$(realpath "$OUT")/reference")
python -m benchmarks.clutter_removal "${ARGS[@]}" --out "$OUT/working_tree"
python -m benchmarks.compare_runs "$OUT/reference" "$OUT/working_tree" --out "$OUT"
