#!/usr/bin/env bash
# Expert demonstrations on static scenes for the embedded VLA (issue "frozen VLA"; paper Section 3:
# the VLA is trained on static scenes only), then one merged dataset for lerobot-train.
#   bash scripts/make_static_vla_data.sh [EPISODES_PER_SCENE=200]
# Resumable: rerun after an interruption and each recording continues where it stopped.
# Training seeds: 0 .. attempts-1 per scene; evaluation uses seeds >= 100000 (never seen here).
set -euo pipefail
cd "$(dirname "$0")/.."
episodes=${1:-200}
record() {  # scene
  local root=data/$1_static_expert resume=false
  if [ -f "$root/meta/lerobot_ahead_recording.json" ]; then resume=true; fi
  .venv/bin/lerobot-ahead-sim-record --config_path="configs/sim_record/$1_$2.yaml" \
    --episodes="$episodes" --dataset.root="$root" --dataset.repo_id="local/$1_static_expert" --resume="$resume"
}
record dyn_conveyor static_expert & record dyn_beam static_expert & wait
record dyn_pole_push static_expert & record dyn_rolling_ball static_expert & wait
rm -rf data/static_expert_4scenes
.venv/bin/lerobot-edit-dataset --new_repo_id=local/static_expert_4scenes --new_root=data/static_expert_4scenes \
  --operation.type=merge \
  --operation.repo_ids="['local/dyn_conveyor_static_expert', 'local/dyn_beam_static_expert', 'local/dyn_pole_push_static_expert', 'local/dyn_rolling_ball_static_expert']" \
  --operation.roots="['data/dyn_conveyor_static_expert', 'data/dyn_beam_static_expert', 'data/dyn_pole_push_static_expert', 'data/dyn_rolling_ball_static_expert']"
echo "merged dataset: data/static_expert_4scenes"
# Training-only target for minivla's auxiliary object-localization loss (configs/minivla/train_static.yaml).
.venv/bin/lerobot-ahead-expose-privileged --dataset.repo_id=local/static_expert_4scenes \
  --dataset.root=data/static_expert_4scenes --output.root=data/static_expert_4scenes_aux --overwrite=true
# minivla trains on relative actions (action - state): LeRobot's own tool recomputes the action statistics
# over every 8-step chunk (policy.chunk_size) in that space; the gripper stays absolute.
rm -rf data/static_expert_4scenes_rel
.venv/bin/lerobot-edit-dataset --repo_id=local/static_expert_4scenes_aux --root=data/static_expert_4scenes_aux \
  --new_repo_id=local/static_expert_4scenes_rel --new_root=data/static_expert_4scenes_rel \
  --operation.type=recompute_stats --operation.relative_action=true --operation.chunk_size=8 \
  --operation.relative_exclude_joints="[gripper]"
echo "training dataset: data/static_expert_4scenes_rel"
