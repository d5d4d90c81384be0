# The embedded VLA `minivla` shipped in checkpoints/minivla_static: one run from scratch within the issue's
# hour on this 2-core machine (paper Section 3; docs/minivla.md, "The shipped checkpoint"): the voting-head
# recipe of train_static_votes.yaml (its comments say what each field does) on the four-scene static set with
# the beam at its fixed height, with the height's own L1 five times heavier (as the fine-tunes of the chain
# before it had it) and no dropout on the attention maps, which on CPU cost a third of a step (1.02 s against
# 0.66 s at batch 32, model alone). 6000 steps took 61 min here (0.61 s/step, 2026-12-24, nothing else running).
# Measured (checkpoint 006000, 158 ms latency): validation seeds 200000..200049 (50 a scene) beam 98%, conveyor
# 98%, pole push 98%, rolling ball 96%; evaluation seeds 100000..100099 (100 a scene) beam 95%, conveyor 100%,
# pole push 95%, rolling ball 91%. The same config at 3300 steps (--steps=3300 --policy.scheduler_decay_steps=3300)
# reached 86 / 100 / 82 / 84% on the validation seeds and was not shipped.
# Data: bash scripts/make_static_vla_votes_data.sh 200 150  (data/static_votes_4scenes_rel, 1400 episodes)
# Run:  lerobot-train --config_path=configs/minivla/train_static_one_hour.yaml
# Resume an interrupted run with
#   lerobot-train --config_path=outputs/train/minivla_static_one_hour/checkpoints/last/pretrained_model/train_config.json --resume=true
dataset:
  repo_id: local/static_votes_4scenes_rel
  root: data/static_votes_4scenes_rel
policy:
  type: minivla
  device: cpu
  push_to_hub: false
  chunk_size: 8
  n_action_steps: 1
  dim_model: 128
  patch_stem: conv
  use_relative_actions: true
  relative_exclude_joints: [gripper]
  state_dims: null
  n_keypoints: 0
  n_encoder_layers: 4
  n_decoder_layers: 2
  object_position_key: observation.privileged.object_position  # training-only target (docs/minivla.md)
  object_position_relative: true
  object_position_loss_weight: 1.0
  object_head_type: votes
  keypoint_camera_position: [1.2, 0.45, 0.9]
  keypoint_camera_target: [0.38, 0.0, 0.22]
  keypoint_camera_fovy_deg: 60.0
  keypoint_loss_weight: 0.2
  vote_loss_weight: 1.0
  vote_readout: camera  # the offset back-projected through the camera, not an MLP guess (docs/minivla.md)
  camera_height: attention
  camera_height_loss_weight: 5.0
  attention_dropout: 0.0  # dropout on the attention maps is a third of a CPU step (docs/minivla.md)
  decode_from_object_head: true
  object_token: true
  object_head_detach: true
  object_teacher_prob: 0.8
  object_teacher_noise_m: 0.005
  reach_loss_weight: 2.0
  object_reach_loss_weight: 2.0
  scheduler_warmup_steps: 100
  scheduler_decay_steps: 6000
output_dir: outputs/train/minivla_static_one_hour
job_name: minivla_static_one_hour
steps: 6000
batch_size: 32
num_workers: 2
seed: 1010
log_freq: 50
save_freq: 1000

wandb:
  enable: false
