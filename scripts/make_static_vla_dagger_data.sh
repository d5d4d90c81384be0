#!/usr/bin/env bash
# DAgger data for the embedded VLA (docs/minivla.md, "DAgger"; Ross et al. 2011): a trained minivla checkpoint
# drives the static scenes and the privileged expert labels every state it visits
# (lerobot-ahead-sim-record --label_with_expert=true); merged with the voting recipe's clean and jittered
# demonstrations (scripts/make_static_vla_votes_data.sh, recorded first) into one training set.
#   bash scripts/make_static_vla_dagger_data.sh CHECKPOINT [EPISODES_PER_SCENE=100] [EXPERT_EXECUTE_PROB=0.3]
# Two recordings per scene side by side (seeds 70000.. and 71000..; this machine has 2 cores), resumable: rerun
# after an interruption. STATIC_VLA_SCENES="dyn_conveyor" limits it to some scenes (the training set is then
# data/static_votes_dagger_<scenes>_rel). Evaluation uses seeds >= 100000, probes 50000..
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/static_vla_data_lib.sh
checkpoint=${1:?usage: bash scripts/make_static_vla_dagger_data.sh CHECKPOINT [EPISODES_PER_SCENE] [EXPERT_EXECUTE_PROB]}
episodes=${2:-100}
beta=${3:-0.3}
if [ ! -f "$checkpoint/config.json" ]; then
  echo "$checkpoint is not a saved policy (no config.json): pass a checkpoint's pretrained_model folder" >&2
  exit 1
fi
require_static expert scripts/make_static_vla_votes_data.sh
require_static jitter scripts/make_static_vla_votes_data.sh
half=$((episodes / 2))
pids=()
for scene in "${scenes[@]}"; do
  for part in a b; do
    seed=70000
    n=$half
    if [ "$part" = b ]; then seed=71000; n=$((episodes - half)); fi
    OMP_NUM_THREADS=1 record_static "dagger_$part" "$scene" "$n" "$seed" --policy.path="$checkpoint" \
      --label_with_expert=true --expert_execute_prob="$beta" &
    pids+=($!)
  done
  for pid in "${pids[@]}"; do wait "$pid" || { echo "a DAgger recording of $scene failed (its log is above)" >&2; exit 1; }; done
  pids=()
done
if [ ${#scenes[@]} -eq 4 ]; then tag=4scenes; else tag=$(IFS=_; echo "${scenes[*]}"); fi
build_training_set "static_votes_dagger_${tag}" expert jitter dagger_a dagger_b
