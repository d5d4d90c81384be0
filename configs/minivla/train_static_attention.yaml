# The attention-head recipe for the embedded VLA `minivla` (static-scene expert demonstrations only, paper
# Section 3): train_static_teacher.yaml (full state, object token, teacher-forced decoder, detached head) with
# the object head reading the patch tokens by attention instead of the spatial-softmax keypoints. A probe of the
# teacher recipe's checkpoint 600 (docs/minivla.md, "Privileged ceiling") showed its keypoints pulled towards
# each other with the hand beside the cup: a 9 cm offset along the belt read as 2 cm, and the decoder, sharp
# on the offset it reads, closed beside the cup.
# Data: as train_static_jitter.yaml (data/static_jitter_4scenes_rel).
# Run:  lerobot-train --config_path=configs/minivla/train_static_attention.yaml
# Budget: about 40 min on this 2-core CPU (1200 steps, ~2 s/step).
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
  object_head_type: attention  # a learned query attends over the patch tokens (keypoints blur the hand and the cup)
  reach_loss_weight: 2.0
  object_reach_loss_weight: 6.0
  scheduler_warmup_steps: 100
  scheduler_decay_steps: 1200
output_dir: outputs/train/minivla_static_attention
job_name: minivla_static
steps: 1200
batch_size: 32
num_workers: 2
seed: 1000
log_freq: 50
save_freq: 300

wandb:
  enable: false
