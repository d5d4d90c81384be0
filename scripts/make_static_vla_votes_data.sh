#!/usr/bin/env bash
# Static-scene demonstrations for the voting-head recipe of the embedded VLA (docs/minivla.md, "Voting head"):
# the clean expert from the ready pose (seeds 0..) and the expert from jittered start poses (seeds 30000..,
# --env.initial_pose_jitter_rad), merged into one training set with relative-action statistics and the
# training-only privileged target. STATIC_VLA_SCENES="dyn_conveyor" limits it to some scenes (default: all
# four; the training set is then data/static_votes_<scenes>_rel); STATIC_VLA_BUILD=0 records without merging, so
# scenes can be recorded with different counts and merged by a last call that records nothing new.
#   bash scripts/make_static_vla_votes_data.sh [CLEAN_EPISODES_PER_SCENE=200] [JITTERED_EPISODES_PER_SCENE=150]
# Resumable: rerun after an interruption and each recording continues where it stopped. Recording the two
# variants shares the data/<scene>_static_expert and _jitter folders of make_static_vla_data.sh and
# make_static_vla_jitter_data.sh (same seeds, same settings). Evaluation uses seeds >= 100000.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/static_vla_data_lib.sh
clean=${1:-200}
jittered=${2:-150}
for scene in "${scenes[@]}"; do  # the scene's two recordings side by side (this machine has 2 cores)
  record_static expert "$scene" "$clean" 0 & first=$!
  record_static jitter "$scene" "$jittered" 30000 --env.initial_pose_jitter_rad=0.2 & second=$!
  wait "$first" || { echo "recording $scene (clean) failed (its log is above)" >&2; exit 1; }
  wait "$second" || { echo "recording $scene (jittered) failed (its log is above)" >&2; exit 1; }
done
if [ "${STATIC_VLA_BUILD:-1}" = 0 ]; then exit 0; fi  # recordings only (a later call with all scenes merges)
if [ ${#scenes[@]} -eq 4 ]; then tag=4scenes; else tag=$(IFS=_; echo "${scenes[*]}"); fi
build_training_set "static_votes_${tag}" expert jitter
