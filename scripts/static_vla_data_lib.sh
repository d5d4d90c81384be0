# Shared steps of the embedded VLA's static-scene data scripts (docs/minivla.md; paper Section 3: the VLA
# is trained on static scenes only). Sourced by scripts/make_static_vla_*.sh, not run on its own.
# STATIC_VLA_SCENES="dyn_conveyor" (space-separated) limits a script to some scenes (default: all four).
read -ra scenes <<< "${STATIC_VLA_SCENES:-dyn_conveyor dyn_beam dyn_pole_push dyn_rolling_ball}"

# record_static VARIANT SCENE EPISODES SEED [extra lerobot-ahead-sim-record args...]
# Records the scene's static expert (configs/sim_record/<scene>_static_expert.yaml) into
# data/<scene>_static_<variant>; continues an interrupted recording (--resume=true) when one is there.
record_static() {
  local variant=$1 scene=$2 episodes=$3 seed=$4
  shift 4
  local root=data/${scene}_static_${variant} resume=false
  if [ -f "$root/meta/lerobot_ahead_recording.json" ]; then resume=true; fi
  .venv/bin/lerobot-ahead-sim-record --config_path="configs/sim_record/${scene}_static_expert.yaml" \
    --episodes="$episodes" --seed="$seed" --dataset.root="$root" \
    --dataset.repo_id="local/${scene}_static_${variant}" --resume="$resume" "$@"
}

# in_pairs FUNCTION: runs FUNCTION for the scenes two at a time (this machine has 2 cores) and stops the
# script when any of them fails (a plain `wait` would carry on to the merge with a recording missing).
in_pairs() {
  local i first second
  for ((i = 0; i < ${#scenes[@]}; i += 2)); do
    "$1" "${scenes[i]}" & first=$!
    if ((i + 1 < ${#scenes[@]})); then "$1" "${scenes[i + 1]}" & second=$!; else second=""; fi
    wait "$first" || { echo "$1 ${scenes[i]} failed (its log is above)" >&2; exit 1; }
    if [ -n "$second" ]; then
      wait "$second" || { echo "$1 ${scenes[i + 1]} failed (its log is above)" >&2; exit 1; }
    fi
  done
}

# require_static VARIANT SCRIPT: stop with a clear message when a recording this script merges is missing.
require_static() {
  local scene
  for scene in "${scenes[@]}"; do
    if [ ! -d "data/${scene}_static_$1" ]; then
      echo "data/${scene}_static_$1 is missing: run bash $2 first" >&2
      exit 1
    fi
  done
}

# build_training_set NAME VARIANT... : merges data/<scene>_static_<variant> for every scene and variant into
# data/<NAME>, adds the training-only privileged target (data/<NAME>_aux, for minivla's object-localization
# loss), and recomputes the action statistics over 8-step relative chunks (data/<NAME>_rel, the training set;
# the gripper stays absolute) with LeRobot's own tool.
build_training_set() {
  local name=$1 scene variant ids="" roots=""
  shift
  for scene in "${scenes[@]}"; do
    for variant in "$@"; do
      ids+="'local/${scene}_static_${variant}', "
      roots+="'data/${scene}_static_${variant}', "
    done
  done
  rm -rf "data/${name}" "data/${name}_aux" "data/${name}_rel"
  .venv/bin/lerobot-edit-dataset --new_repo_id="local/${name}" --new_root="data/${name}" \
    --operation.type=merge --operation.repo_ids="[${ids%, }]" --operation.roots="[${roots%, }]"
  .venv/bin/lerobot-ahead-expose-privileged --dataset.repo_id="local/${name}" \
    --dataset.root="data/${name}" --output.root="data/${name}_aux" --overwrite=true
  .venv/bin/lerobot-edit-dataset --repo_id="local/${name}_aux" --root="data/${name}_aux" \
    --new_repo_id="local/${name}_rel" --new_root="data/${name}_rel" \
    --operation.type=recompute_stats --operation.relative_action=true --operation.chunk_size=8 \
    --operation.relative_exclude_joints="[gripper]"
  echo "training dataset: data/${name}_rel"
}
