#!/usr/bin/env bash
# Reproduce the shipped depth prior from nothing: render the data, train its stages, export the
# weights with their record, evaluate them on the test split of objects.
#   bash scripts/train_depth_prior.sh   # rerun after a stop to resume
# The shipped run took 129 min of training and about 25 min of rendering on 2 cores shared with
# other jobs.
# Every step resumes: the renderer skips shards that exist, each training stage continues from
# its run directory's last.pt and does nothing once finished. The stages are those recorded in
# rgbgrasp_agent/depth_prior/weights/depthnet_v1.json; the first was stopped by hand after 2 of
# its 6 planned epochs, which --stop-after-epochs 2 repeats. Session-time limits (--max-minutes)
# of the recorded commands are left out: here a stage always runs to its end.
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL="${MUJOCO_GL:-egl}"
D=runs/depth_prior
DATA="$D/data"
dataset() { python -m benchmarks.depth_prior.depth_prior_data "$@"; }
trainer() { python -m rgbgrasp_agent.depth_prior.train "$@"; }

# Data: environment renders of the train split (two processes), procedural scenes, and
# environment renders of other scenes for validation and of the test split for evaluation.
ENV_TRAIN=(--source env --object-set train --robot panda --out "$DATA/env_train" --num-shards 80
  --scenes-per-shard 2 --trajectory-views-per-scene 6 --random-views-per-scene 14 --seed 0
  --workers 2)
dataset "${ENV_TRAIN[@]}" --worker 0 & first=$!
dataset "${ENV_TRAIN[@]}" --worker 1
wait "$first"
dataset --source synthetic --out "$DATA/synthetic" --num-shards 64 --scenes-per-shard 4 \
  --synthetic-views-per-scene 8 --seed 100
dataset --source env --object-set train --robot panda --out "$DATA/env_val" --num-shards 8 \
  --scenes-per-shard 1 --trajectory-views-per-scene 6 --random-views-per-scene 6 --seed 2000
dataset --source env --object-set test --robot panda --out "$DATA/env_test" --num-shards 64 \
  --scenes-per-shard 2 --trajectory-views-per-scene 6 --random-views-per-scene 6 --seed 1000

COMMON=(--val-data "$DATA/env_val" --batch-size 8 --threads 1 --log-every 50)
# 1. Whole-image terms on environment and procedural renders.
trainer --data "$DATA/env_train" "$DATA/synthetic" --run-dir "$D/v0" --epochs 6 \
  --stop-after-epochs 2 "${COMMON[@]}"
# 2-3. The object-pixel term, environment renders only.
trainer --data "$DATA/env_train" --run-dir "$D/v1_objects" --init-from "$D/v0/last.pt" \
  --object-weight 1.0 --lr 1e-3 --warmup-steps 50 --epochs 5 "${COMMON[@]}"
trainer --data "$DATA/env_train" --run-dir "$D/v2_objects" --init-from "$D/v1_objects/best.pt" \
  --object-weight 1.0 --lr 5e-4 --warmup-steps 20 --epochs 2 --seed 1 "${COMMON[@]}"
# 4. The rank term on object-pixel pairs.
trainer --data "$DATA/env_train" --run-dir "$D/v3_rank" --init-from "$D/v2_objects/best.pt" \
  --object-weight 1.0 --rank-weight 2.0 --lr 1e-3 --warmup-steps 50 --epochs 6 "${COMMON[@]}"
trainer --data "$DATA/env_train" --run-dir "$D/v5_rank" --init-from "$D/v3_rank/best.pt" \
  --object-weight 1.0 --rank-weight 2.0 --lr 5e-4 --warmup-steps 20 --epochs 4 --seed 1 "${COMMON[@]}"

python -m rgbgrasp_agent.depth_prior.export --run-dir "$D/v5_rank" \
  --out rgbgrasp_agent/depth_prior/weights/depthnet_v1.pt
python -m benchmarks.depth_prior.depth_prior_eval --data "$DATA/env_test"
