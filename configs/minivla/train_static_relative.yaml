# The relative-action recipe for the embedded VLA `minivla` (static-scene expert demonstrations only, paper
# Section 3). Not the recipe shipped then (that was train_static.yaml): measured 2026-12-17 it replays
# the expert far more closely but grasps less often in closed loop (docs/minivla.md, "relative actions").
# Data: bash scripts/make_static_vla_data.sh   (4 scenes x 200 episodes, merged; then
#       observation.privileged.object_position exposed for the auxiliary localization loss and the
#       action statistics recomputed relative to the state, chunk 8: data/static_expert_4scenes_rel)
# Run:  lerobot-train --config_path=configs/minivla/train_static_relative.yaml
# Budget: 44 min on this 2-core CPU (1200 steps, 2.0 s/step).
dataset:
  repo_id: local/static_expert_4scenes_rel
  root: data/static_expert_4scenes_rel
policy:
  type: minivla
  device: cpu
  push_to_hub: false
  chunk_size: 8
  n_action_steps: 1
  dim_model: 128
  # Relative actions (target - TCP for x, y, z, yaw; gripper absolute), with LeRobot's relative/absolute
  # processor pair: the arm servoes to where the image says the cup is relative to the hand.
  use_relative_actions: true
  relative_exclude_joints: [gripper]
  # TCP z, yaw, gripper opening only: without x, y the offset to the cup must come from the image
  # (with them, "go to the mean cup position" is a shortcut from proprioception).
  state_dims: [2, 3, 4]
  n_encoder_layers: 4
  n_decoder_layers: 2
  object_position_key: observation.privileged.object_position  # training-only target (docs/minivla.md)
  object_position_relative: true  # regress object - TCP: robust to the per-episode camera jitter
  object_position_loss_weight: 1.0
  # Supervised keypoints: keypoint 0 trained towards the patch the cup projects to, keypoint 1 the TCP's, through
  # the benchmark cell's camera (lerobot_ahead.sim.scene_builder.CameraPose; per-episode jitter ~5 px).
  keypoint_camera_position: [1.2, 0.45, 0.9]
  keypoint_camera_target: [0.38, 0.0, 0.22]
  keypoint_camera_fovy_deg: 60.0
  keypoint_loss_weight: 0.2
  decode_from_object_head: true  # the head's cup-to-hand offset reaches the action through a linear skip
  reach_loss_weight: 2.0  # frames that need a long reach (13% of them) weigh up to ~14x (docs/minivla.md)
  scheduler_warmup_steps: 100
  scheduler_decay_steps: 1200
output_dir: outputs/train/minivla_static_relative
job_name: minivla_static
steps: 1200
batch_size: 32
num_workers: 2
seed: 1000
log_freq: 50
save_freq: 300

wandb:
  enable: false
