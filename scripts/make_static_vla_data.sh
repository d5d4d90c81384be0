#!/usr/bin/env bash
# Expert demonstrations on static scenes for the embedded VLA (issue "frozen VLA"; paper Section 3:
# the VLA is trained on static scenes only), then one merged dataset for lerobot-train
# (data/static_expert_4scenes_rel: relative-action statistics and the training-only privileged target).
#   bash scripts/make_static_vla_data.sh [EPISODES_PER_SCENE=200]
# Resumable: rerun after an interruption and each recording continues where it stopped.
# Training seeds: 0 .. attempts-1 per scene; evaluation uses seeds >= 100000 (never seen here).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/static_vla_data_lib.sh
episodes=${1:-200}
record() { record_static expert "$1" "$episodes" 0; }
in_pairs record
build_training_set static_expert_4scenes expert
