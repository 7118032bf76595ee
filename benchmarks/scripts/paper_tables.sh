#!/usr/bin/env bash
# The clutter-removal runs behind benchmarks/results/clutter_removal.{json,md} (the paper's
# Tables I-IV in shape). Each run directory lives under benchmarks/results/runs/ and is
# committed as it grows: a run longer than one sitting is continued with the same command,
# which resumes from the directory without losing or repeating a round.
#   bash benchmarks/scripts/paper_tables.sh            # continue every run, then rebuild the tables
set -euo pipefail
cd "$(dirname "$0")/../.."
export MUJOCO_GL="${MUJOCO_GL:-egl}"
. benchmarks/scripts/run_or_resume.sh

# Table III-IV shape: every method on the approach trajectory, pile and packed, diffuse and mixed.
run approach_rgbd --methods rgbd-single rgbd-fused gt-depth \
  --scenes pile packed --materials diffuse mixed --trajectories approach --rounds 20
# The NeRF methods train from scratch on every observation, as the paper does. A warm start from
# the round's previous NeRF (the plug-in benchmarks/studies/warm_start.py) takes a third of the
# time but changes the method: with uniform rays a lifted object survived as a ghost that grasps
# closed on, and the change-focused rays that remove it cost depth accuracy
# (benchmarks/results/nerf_warm_start.md).
run approach_nerf --methods rgbgrasp rgbgrasp-no-rank instant-ngp \
  --scenes pile packed --materials diffuse mixed --trajectories approach --rounds 20
# Table I-II shape: view ranges for the NeRF methods, mixed materials.
run view_ranges --methods rgbgrasp instant-ngp --scenes pile packed --materials mixed \
  --trajectories circular-90 circular-180 circular-360 --rounds 10

# --publish: the report writes into benchmarks/results/ only when asked (recorded there as
# --out benchmarks/results --name clutter_removal, so an unchanged rebuild changes no byte).
# The three runs above only: runs/ also holds other studies' rounds (detector_*, on the same
# seeds), which would count twice in a cell.
python -m benchmarks.clutter_removal_report "$RUNS"/approach_nerf/ "$RUNS"/approach_rgbd/ \
  "$RUNS"/view_ranges/ --publish
# Why the approach rows' grasps failed: their logged grasps replayed against the true surfaces.
python -m benchmarks.clutter_removal_failures "$RUNS"/approach_nerf "$RUNS"/approach_rgbd \
  --out benchmarks/results/failure_diagnoses --workers "$WORKERS"
