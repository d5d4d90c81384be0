#!/usr/bin/env bash
# DART demonstrations on static scenes for the embedded VLA (docs/minivla.md, "DART data"): the expert
# recorded with execution noise (lerobot-ahead-sim-record --action_noise_m; labels stay clean), merged
# with the clean demonstrations of scripts/make_static_vla_data.sh (run that first), then the same
# privileged-target and relative-stats steps.
#   bash scripts/make_static_vla_dart_data.sh [EPISODES_PER_SCENE=120] [NOISE_M=0.01]
# Resumable: rerun after an interruption and each recording continues where it stopped.
# Seeds 20000.. (the clean recordings use 0.., probes 50000.., evaluation >= 100000).
set -euo pipefail
cd "$(dirname "$0")/.."
episodes=${1:-120}
noise=${2:-0.01}
scenes=(dyn_conveyor dyn_beam dyn_pole_push dyn_rolling_ball)
for scene in "${scenes[@]}"; do
  if [ ! -d "data/${scene}_static_expert" ]; then
    echo "data/${scene}_static_expert is missing: run bash scripts/make_static_vla_data.sh first" >&2
    exit 1
  fi
done
record() {  # scene
  local root=data/$1_static_dart resume=false
  if [ -f "$root/meta/lerobot_ahead_recording.json" ]; then resume=true; fi
  .venv/bin/lerobot-ahead-sim-record --config_path="configs/sim_record/$1_static_expert.yaml" \
    --episodes="$episodes" --seed=20000 --action_noise_m="$noise" --action_noise_tau_s=0.5 \
    --dataset.root="$root" --dataset.repo_id="local/$1_static_dart" --resume="$resume"
}
record dyn_conveyor & record dyn_beam & wait
record dyn_pole_push & record dyn_rolling_ball & wait
ids="" roots=""
for scene in "${scenes[@]}"; do
  ids+="'local/${scene}_static_expert', 'local/${scene}_static_dart', "
  roots+="'data/${scene}_static_expert', 'data/${scene}_static_dart', "
done
rm -rf data/static_dart_4scenes data/static_dart_4scenes_aux data/static_dart_4scenes_rel
.venv/bin/lerobot-edit-dataset --new_repo_id=local/static_dart_4scenes --new_root=data/static_dart_4scenes \
  --operation.type=merge --operation.repo_ids="[${ids%, }]" --operation.roots="[${roots%, }]"
.venv/bin/lerobot-ahead-expose-privileged --dataset.repo_id=local/static_dart_4scenes \
  --dataset.root=data/static_dart_4scenes --output.root=data/static_dart_4scenes_aux --overwrite=true
.venv/bin/lerobot-edit-dataset --repo_id=local/static_dart_4scenes_aux --root=data/static_dart_4scenes_aux \
  --new_repo_id=local/static_dart_4scenes_rel --new_root=data/static_dart_4scenes_rel \
  --operation.type=recompute_stats --operation.relative_action=true --operation.chunk_size=8 \
  --operation.relative_exclude_joints="[gripper]"
echo "training dataset: data/static_dart_4scenes_rel"
