#!/usr/bin/env bash
# Jittered-start demonstrations on static scenes for the embedded VLA (docs/minivla.md, "Jittered starts"):
# the expert recorded from a seeded random arm pose around the ready pose (--env.initial_pose_jitter_rad),
# so the cup-to-hand offset at the start of an episode varies (with a fixed ready pose it is nearly the
# scene's own spread, and the object head learns its mean). Merged with the clean and DART demonstrations
# of scripts/make_static_vla_data.sh and scripts/make_static_vla_dart_data.sh (run those first).
#   bash scripts/make_static_vla_jitter_data.sh [EPISODES_PER_SCENE=150] [JITTER_RAD=0.2]
# Resumable: rerun after an interruption and each recording continues where it stopped.
# Seeds 30000.. (clean 0.., DART 20000.., probes 50000.., evaluation >= 100000).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/static_vla_data_lib.sh
episodes=${1:-150}
jitter=${2:-0.2}
require_static expert scripts/make_static_vla_data.sh
require_static dart scripts/make_static_vla_dart_data.sh
record() { record_static jitter "$1" "$episodes" 30000 --env.initial_pose_jitter_rad="$jitter"; }
in_pairs record
build_training_set static_jitter_4scenes expert dart jitter
