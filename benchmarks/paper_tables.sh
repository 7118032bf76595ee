#!/usr/bin/env bash
# The clutter-removal runs behind benchmarks/results/clutter_removal.{json,md} (the paper's
# Tables I-IV in shape). Each run directory lives under benchmarks/results/runs/ and is
# committed as it grows: a run longer than one sitting is continued with the same command,
# which resumes from the directory without losing or repeating a round.
#   bash benchmarks/paper_tables.sh            # continue every run, then rebuild the tables
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL="${MUJOCO_GL:-egl}"
RUNS=benchmarks/results/runs
WORKERS="${WORKERS:-2}"

run() {  # run <dir> <benchmark arguments...>: start the run, or resume it if it exists
  local dir="$RUNS/$1"; shift
  if [ -f "$dir/config.json" ]; then
    python -m benchmarks.clutter_removal --resume "$dir" --workers "$WORKERS"
  else
    python -m benchmarks.clutter_removal "$@" --out "$dir" --workers "$WORKERS"
  fi
}

# Table III-IV shape: every method on the approach trajectory, pile and packed, diffuse and mixed.
run approach_rgbd --methods rgbd-single rgbd-fused gt-depth \
  --scenes pile packed --materials diffuse mixed --trajectories approach --rounds 20
# NeRF attempts after the first of a round warm-start from the previous one for 100 steps
# (benchmarks/results/nerf_warm_start.md: a third of the time, depth RMSE within +-20%).
run approach_nerf --methods rgbgrasp rgbgrasp-no-rank instant-ngp \
  --scenes pile packed --materials diffuse mixed --trajectories approach --rounds 20 \
  --nerf-warm-start-steps 100
# Table I-II shape: view ranges for the NeRF methods, mixed materials.
run view_ranges --methods rgbgrasp instant-ngp --scenes pile packed --materials mixed \
  --trajectories circular-90 circular-180 circular-360 --rounds 10 --nerf-warm-start-steps 100

python -m benchmarks.clutter_removal_report "$RUNS"/*/ --out benchmarks/results --name clutter_removal
