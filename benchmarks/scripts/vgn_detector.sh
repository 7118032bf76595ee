#!/usr/bin/env bash
# VGN's published network (ethz-asl/vgn, `assets/models/vgn_conv.pth` of its devel branch at
# commit b47ab53, removed from the repository in the next commit) as the grasp detector of the
# ground-truth and fused sensor-depth methods, against the built-in antipodal detector on the
# same seeded scenes, pile and packed, mixed materials, approach trajectory. No third-party
# weights ship with this project: point VGN_CHECKPOINT at your copy.
#   VGN_CHECKPOINT=/path/to/vgn_conv.pth bash benchmarks/scripts/vgn_detector.sh
set -euo pipefail
cd "$(dirname "$0")/../.."
: "${VGN_CHECKPOINT:?set VGN_CHECKPOINT to the path of vgn_conv.pth}"
. benchmarks/scripts/run_or_resume.sh
CELLS=(--methods gt-depth rgbd-fused --scenes pile packed --materials mixed --rounds 10)

run detector_antipodal "${CELLS[@]}"
run detector_vgn "${CELLS[@]}" --detector vgn --detector-option "checkpoint=$VGN_CHECKPOINT"
python -m benchmarks.clutter_removal_report "$RUNS"/detector_antipodal "$RUNS"/detector_vgn \
  --publish --name vgn_detector --reference gt-depth
