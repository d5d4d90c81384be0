#!/usr/bin/env bash
# In-domain data for AHEAD's world model on dyn_conveyor (paper Appendix A, "Phase 3": fine-tuning on
# the deployment domain), then the one-time encodings (Phase 1): motion features and the frozen VLA's
# patch tokens.
#   bash scripts/make_ahead_conveyor_data.sh record    # expert episodes (constant 5-25, 30, 40 cm/s; accelerate)
#   bash scripts/make_ahead_conveyor_data.sh encode [BACKBONE=checkpoints/minivla_static_2026_12_22]
# Resumable: recordings continue where they stopped; the encoders skip finished outputs.
# Training seeds only (0..49999); evaluation uses seeds >= 100000.
set -euo pipefail
cd "$(dirname "$0")/.."
parts=(nominal 30 40 accelerate)
case "${1:-record}" in
  record)
    for part in "${parts[@]}"; do
      root=data/dyn_conveyor_ahead_$part resume=false
      if [ -f "$root/meta/lerobot_ahead_recording.json" ]; then resume=true; fi
      .venv/bin/lerobot-ahead-sim-record --config_path="configs/sim_record/dyn_conveyor_ahead_$part.yaml" --resume="$resume"
    done
    rm -rf data/dyn_conveyor_ahead
    repo_ids=$(printf "'local/dyn_conveyor_ahead_%s', " "${parts[@]}")
    roots=$(printf "'data/dyn_conveyor_ahead_%s', " "${parts[@]}")
    .venv/bin/lerobot-edit-dataset --new_repo_id=local/dyn_conveyor_ahead --new_root=data/dyn_conveyor_ahead \
      --operation.type=merge --operation.repo_ids="[${repo_ids%, }]" --operation.roots="[${roots%, }]"
    ;;
  encode)
    backbone=${2:-checkpoints/minivla_static_2026_12_22}
    if [ ! -d data/dyn_conveyor_ahead_motion ]; then
      .venv/bin/lerobot-ahead-enrich-motion --dataset.repo_id=local/dyn_conveyor_ahead --dataset.root=data/dyn_conveyor_ahead \
        --output.repo_id=local/dyn_conveyor_ahead_motion --output.root=data/dyn_conveyor_ahead_motion --executor.workers=2
    fi
    .venv/bin/lerobot-ahead-cache-tokens --dataset.repo_id=local/dyn_conveyor_ahead_motion \
      --dataset.root=data/dyn_conveyor_ahead_motion --backbone.path="$backbone" \
      --output.repo_id=local/dyn_conveyor_ahead_tokens --output.root=data/dyn_conveyor_ahead_tokens
    ;;
  *) echo "usage: $0 record | encode [BACKBONE]" >&2; exit 2 ;;
esac
