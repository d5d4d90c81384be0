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
source scripts/static_vla_data_lib.sh
episodes=${1:-120}
noise=${2:-0.01}
require_static expert scripts/make_static_vla_data.sh
record() { record_static dart "$1" "$episodes" 20000 --action_noise_m="$noise" --action_noise_tau_s=0.5; }
in_pairs record
build_training_set static_dart_4scenes expert dart
