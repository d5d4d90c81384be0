#!/usr/bin/env bash
# Reach-noise demonstrations on static scenes for the embedded VLA (docs/minivla.md, "Privileged ceiling"):
# the expert recorded with execution noise during the reach only (--action_noise_reach_s: the executed target
# wanders NOISE_M off during the episode's first second, then the noise fades out and the expert re-centres
# before it descends; labels stay the expert's clean actions), from jittered start poses. The hand then
# hovers centimetres off the cup in every direction on many frames, which the object head has to see to
# learn the offset along the belt. Merged with the clean, DART and jittered demonstrations (run
# scripts/make_static_vla_data.sh, make_static_vla_dart_data.sh and make_static_vla_jitter_data.sh first).
#   bash scripts/make_static_vla_reach_noise_data.sh [EPISODES_PER_SCENE=150] [NOISE_M=0.03] [REACH_S=1.0]
# Resumable: rerun after an interruption and each recording continues where it stopped.
# Seeds 40000.. (clean 0.., DART 20000.., jitter 30000.., probes 50000.., evaluation >= 100000).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/static_vla_data_lib.sh
episodes=${1:-150}
noise=${2:-0.03}
reach=${3:-1.0}
require_static expert scripts/make_static_vla_data.sh
require_static dart scripts/make_static_vla_dart_data.sh
require_static jitter scripts/make_static_vla_jitter_data.sh
record() {
  record_static reach "$1" "$episodes" 40000 --env.initial_pose_jitter_rad=0.2 \
    --action_noise_m="$noise" --action_noise_reach_s="$reach"
}
in_pairs record
build_training_set static_reach_4scenes expert dart jitter reach
