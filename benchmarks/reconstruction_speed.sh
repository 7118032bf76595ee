#!/usr/bin/env bash
# Seconds and depth RMSE of rgbgrasp's reconstruction at 1 and 2 torch threads and at the
# default 300 steps and fewer, on the same env scenes (pile and packed, diffuse and mixed, the
# approach trajectory): issue 24's speed targets (<= 15 s with one thread, <= 10 s with two).
# Run it on an otherwise idle machine; compare figures of one run only.
#   bash benchmarks/reconstruction_speed.sh            # SCENES=2 STEPS="300 150" by default
set -euo pipefail
cd "$(dirname "$0")/.."
SCENES="${SCENES:-2}"
STEPS="${STEPS:-300 150}"
# The C++ kernel's one-time build must not count inside the first fit's time.
python -c "from rgbgrasp_agent.nerf.encodings import load_kernel; load_kernel()"
for threads in 1 2; do
  for steps in $STEPS; do
    python -m benchmarks.nerf_reconstruction --source env --scenes "$SCENES" \
      --kinds pile,packed --materials diffuse,mixed --trajectories approach --presets rgbgrasp \
      --budget 1000 --max-steps "$steps" --threads "$threads" \
      --out "benchmarks/results/reconstruction_speed_${threads}t_${steps}.json"
  done
done
