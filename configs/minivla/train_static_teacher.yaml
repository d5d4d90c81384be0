# The teacher-forced recipe for the embedded VLA `minivla` (static-scene expert demonstrations only, paper
# Section 3): the jittered-start recipe (train_static_jitter.yaml, same data) changed where a probe with the
# true cup position said it must change (docs/minivla.md, "Privileged ceiling"):
# - the decoder reads the full observation.state (TCP x, y, z, yaw, gripper, joints): a decoder given the true
#   cup-to-TCP offset grasped 88% +- 4.6 with it, 80% +- 5.7 with z, yaw and gripper only
#   (benchmarks/privileged_ceiling.py, 50 episodes);
# - the object head's cup-to-TCP offset is one memory token of the decoder (object_token), and in training the
#   decoder reads the recorded offset instead (object_teacher_prob: 1): the decoder learns the action as a
#   sharp function of the offset, the head is trained by its own loss only (object_head_detach), with episode
#   starts weighted up (object_reach_loss_weight). At inference the decoder reads the head, i.e. the tokens.
# Data: as train_static_jitter.yaml (data/static_jitter_4scenes_rel).
# Run:  lerobot-train --config_path=configs/minivla/train_static_teacher.yaml
# Budget: about 45 min on this 2-core CPU (1200 steps, ~2 s/step).
dataset:
  repo_id: local/static_jitter_4scenes_rel
  root: data/static_jitter_4scenes_rel
policy:
  type: minivla
  device: cpu
  push_to_hub: false
  chunk_size: 8
  n_action_steps: 1
  dim_model: 128
  use_relative_actions: true
  relative_exclude_joints: [gripper]
  state_dims: null
  n_encoder_layers: 4
  n_decoder_layers: 2
  object_position_key: observation.privileged.object_position  # training-only target (docs/minivla.md)
  object_position_relative: true
  object_position_loss_weight: 1.0
  keypoint_camera_position: [1.2, 0.45, 0.9]
  keypoint_camera_target: [0.38, 0.0, 0.22]
  keypoint_camera_fovy_deg: 60.0
  keypoint_loss_weight: 0.2
  decode_from_object_head: true
  object_token: true
  object_head_detach: true
  object_teacher_prob: 1.0
  object_teacher_noise_m: 0.0
  reach_loss_weight: 2.0
  object_reach_loss_weight: 6.0
  scheduler_warmup_steps: 100
  scheduler_decay_steps: 1200
output_dir: outputs/train/minivla_static_teacher
job_name: minivla_static
steps: 1200
batch_size: 32
num_workers: 2
seed: 1000
log_freq: 50
save_freq: 300

wandb:
  enable: false
