#!/usr/bin/env bash
# The AHEAD checkpoint for dyn_conveyor, end to end (docs/ahead.md):
#   bash scripts/train_ahead_conveyor.sh [WM_STEPS=800] [ALIGN_STEPS=150] [WM_CONFIG=configs/ahead/world_model_conveyor.yaml] [OUT=checkpoints/ahead_conveyor] [ALIGN_CONFIG=configs/ahead/alignment_conveyor.yaml]
# 1. world model (WM_CONFIG), 2. alignment (ALIGN_STEPS=0 skips it: the alignment layer stays its identity
# initialization), 3. tau_u on the world model's training episodes (WM_CONFIG's dataset). A finished
# world-model stage (the config's output_dir) is reused: delete that folder to retrain it; the alignment
# stage always reruns. Needs the token dataset WM_CONFIG names (bash scripts/make_ahead_conveyor_data.sh) and
# the frozen VLA it names. Writes OUT.
# The shipped checkpoint: bash scripts/train_ahead_conveyor.sh 1200 0 configs/ahead/world_model_conveyor_bridge.yaml
set -euo pipefail
cd "$(dirname "$0")/.."
wm_steps=${1:-800}
align_steps=${2:-150}
wm_config=${3:-configs/ahead/world_model_conveyor.yaml}
out=${4:-checkpoints/ahead_conveyor}
align_config=${5:-configs/ahead/alignment_conveyor.yaml}
align_dir=$(sed -n 's/^output_dir: *//p' "$align_config")
wm_dir=$(sed -n 's/^output_dir: *//p' "$wm_config")
tokens_repo_id=$(sed -n 's/^  repo_id: *//p' "$wm_config" | head -1)
tokens_root=$(sed -n 's/^  root: *//p' "$wm_config" | head -1)
if [ -z "$wm_dir" ]; then
  echo "$wm_config names no output_dir" >&2
  exit 2
fi
wm=$wm_dir/checkpoints/last/pretrained_model
if [ -f "$wm/model.safetensors" ]; then
  echo "world-model stage already trained: $wm"
else
  rm -rf "$wm_dir"
  .venv/bin/lerobot-train --config_path="$wm_config" --steps="$wm_steps" \
    --policy.scheduler_decay_steps="$wm_steps" --save_freq="$wm_steps"
fi
if [ "$align_steps" -gt 0 ]; then
  rm -rf "$align_dir"
  .venv/bin/lerobot-train --config_path="$align_config" --steps="$align_steps" \
    --save_freq="$align_steps" --policy.path="$wm" \
    --policy.stage=alignment --policy.scheduler_warmup_steps=20 --policy.scheduler_decay_steps="$align_steps"
  final=$align_dir/checkpoints/last/pretrained_model
else
  final=$wm_dir/without_alignment
  rm -rf "$final"
  cp -r "$wm" "$final"
fi
.venv/bin/lerobot-ahead-calibrate --config_path=configs/ahead/calibrate_tau_u.yaml --policy_path="$final" \
  --dataset_repo_id="$tokens_repo_id" --dataset_root="$tokens_root"
rm -rf "$out"
cp -r "$final" "$out"
echo "AHEAD checkpoint: $out"
