#!/usr/bin/env bash
# In-domain data for AHEAD's world model on dyn_conveyor (paper Appendix A, "Phase 3": fine-tuning on
# the deployment domain), then the one-time encodings (Phase 1): motion features and the frozen VLA's
# patch tokens (tied to that backbone: a new VLA needs its own token folder).
#   bash scripts/make_ahead_conveyor_data.sh record    # expert episodes (constant 5-25, 30, 40 cm/s; accelerate)
#   bash scripts/make_ahead_conveyor_data.sh encode [BACKBONE=checkpoints/minivla_static_2026_12_22] [TOKENS=data/dyn_conveyor_ahead_tokens]
#   bash scripts/make_ahead_conveyor_data.sh record-hold   # hand-held futures (constant 5-25, 30, 40 cm/s)
#   bash scripts/make_ahead_conveyor_data.sh encode-hold [BACKBONE=checkpoints/minivla_static] [TOKENS=data/dyn_conveyor_ahead_hold_full_tokens]
#   bash scripts/make_ahead_conveyor_data.sh record-hold-mixed   # the same plus 40 at rest (0 cm/s)
#   bash scripts/make_ahead_conveyor_data.sh encode-hold-mixed [BACKBONE=checkpoints/minivla_static] [TOKENS=data/dyn_conveyor_ahead_hold_mixed_tokens] [ADAPTER=minivla|minivla_stem] [ESTIMATOR=dis|farneback]
#     (ADAPTER: where the VLA is cut, minivla_adapter.py; ESTIMATOR: the motion features' flow, a non-default
#     one in data/NAME_motion_ESTIMATOR; the policy must then run with the same --policy.motion_estimator)
# Resumable: recordings continue where they stopped; the encoders skip finished outputs.
# Training seeds only (0..49999); evaluation uses seeds >= 100000.
set -euo pipefail
cd "$(dirname "$0")/.."

# record_parts NAME PART...: record configs/sim_record/dyn_conveyor_ahead_<PART>.yaml (resuming), merge into NAME
record_parts() {
  local name=$1 part root resume repo_ids roots
  shift
  for part in "$@"; do
    root=data/dyn_conveyor_ahead_$part resume=false
    if [ -f "$root/meta/lerobot_ahead_recording.json" ]; then resume=true; fi
    .venv/bin/lerobot-ahead-sim-record --config_path="configs/sim_record/dyn_conveyor_ahead_$part.yaml" --resume="$resume"
  done
  rm -rf "data/$name"
  repo_ids=$(printf "'local/dyn_conveyor_ahead_%s', " "$@")
  roots=$(printf "'data/dyn_conveyor_ahead_%s', " "$@")
  .venv/bin/lerobot-edit-dataset --new_repo_id="local/$name" --new_root="data/$name" \
    --operation.type=merge --operation.repo_ids="[${repo_ids%, }]" --operation.roots="[${roots%, }]"
}

# encode NAME BACKBONE TOKENS [ADAPTER] [ESTIMATOR]: motion features (once per estimator) and the backbone's
# tokens of data/NAME
encode() {
  local name=$1 backbone=$2 tokens=$3 adapter=${4:-minivla} estimator=${5:-dis} motion
  motion=${name}_motion
  if [ "$estimator" != dis ]; then motion=${name}_motion_$estimator; fi
  if [ ! -d "data/$motion" ]; then
    .venv/bin/lerobot-ahead-enrich-motion --dataset.repo_id="local/$name" --dataset.root="data/$name" \
      --output.repo_id="local/$motion" --output.root="data/$motion" --estimator="$estimator" --executor.workers=2
  fi
  .venv/bin/lerobot-ahead-cache-tokens --dataset.repo_id="local/$motion" \
    --dataset.root="data/$motion" --backbone.path="$backbone" --backbone.adapter="$adapter" \
    --output.repo_id="local/$(basename "$tokens")" --output.root="$tokens"
}

case "${1:-record}" in
  record) record_parts dyn_conveyor_ahead nominal 30 40 accelerate ;;
  encode) encode dyn_conveyor_ahead "${2:-checkpoints/minivla_static_2026_12_22}" "${3:-data/dyn_conveyor_ahead_tokens}" ;;
  record-hold) record_parts dyn_conveyor_ahead_hold_full hold_nominal hold_30 hold_40 ;;
  encode-hold) encode dyn_conveyor_ahead_hold_full "${2:-checkpoints/minivla_static}" "${3:-data/dyn_conveyor_ahead_hold_full_tokens}" ;;
  record-hold-mixed) record_parts dyn_conveyor_ahead_hold_mixed hold_nominal hold_30 hold_40 hold_static ;;
  encode-hold-mixed) encode dyn_conveyor_ahead_hold_mixed "${2:-checkpoints/minivla_static}" "${3:-data/dyn_conveyor_ahead_hold_mixed_tokens}" "${4:-minivla}" "${5:-dis}" ;;
  *) echo "usage: $0 record | encode [BACKBONE] [TOKENS] | record-hold[-mixed] | encode-hold[-mixed] [BACKBONE] [TOKENS]" >&2; exit 2 ;;
esac
