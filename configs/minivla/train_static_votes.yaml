# The voting-head recipe for the embedded VLA `minivla` (static-scene expert demonstrations only, paper
# Section 3; docs/minivla.md, "Voting head"). The object head is `object_head_type: votes`: every patch token
# scores how much of the cup and of the TCP it sees and votes for their image positions relative to its own
# patch centre (trained on the camera projections: cross-entropy on the scores, L1 on the voted positions),
# and an MLP turns the two positions into the cup-to-TCP offset the decoder reads as a memory token. The
# decoder reads the full state: with the true offset and the joints a cloned decoder grasps 100% of static
# conveyor episodes, with TCP z, yaw and gripper only 74% (benchmarks/privileged_ceiling.py, docs/minivla.md).
# The offset is geometry, not an MLP (vote_readout: camera; docs/minivla.md, "A camera readout"): the TCP's
# voted point against its projection measures the episode's camera jitter, the cup's point so corrected is
# back-projected onto the plane at the cup's height, read by a learned query over the tokens.
# The patch tokens come from a convolutional stem (patch_stem: conv; docs/minivla.md, "A convolutional stem"):
# on the conveyor alone it votes within 0.116 patches at step 950 against 0.18 for the linear stem.
# Data: bash scripts/make_static_vla_votes_data.sh 200 150  (data/static_votes_4scenes_rel, 1400 episodes)
# Run:  lerobot-train --config_path=configs/minivla/train_static_votes.yaml
# Checkpoint 002400 of this run on the scenes before the supports (46 min here on 2026-12-18, ~1.1 s/step) is
# what the shipped checkpoints/minivla_static was fine-tuned from (configs/minivla/finetune_static_full.yaml):
# static success conveyor 56%, beam 46%, pole push 96%, rolling ball 92% (100 episodes each; docs/minivla.md).
# On the scenes with supports and --policy.camera_height_loss_weight=5.0 (74 min on 2026-12-21's slower VM):
# 89 / 84 / 80 / 65% (docs/minivla.md, "From scratch on the scenes with supports"; not shipped); as it is here
# (height weight 1.0; 93 min on 2026-12-21): 91 / 80 / 88 / 63% (not shipped either). Resume an interrupted run with
#   lerobot-train --config_path=outputs/train/minivla_static_votes/checkpoints/last/pretrained_model/train_config.json --resume=true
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
  camera_height_loss_weight: 1.0
  decode_from_object_head: true
  object_token: true
  object_head_detach: true
  object_teacher_prob: 0.8
  object_teacher_noise_m: 0.005
  reach_loss_weight: 2.0
  object_reach_loss_weight: 2.0
  scheduler_warmup_steps: 100
  scheduler_decay_steps: 2400
output_dir: outputs/train/minivla_static_votes
job_name: minivla_static
steps: 2400
batch_size: 32
num_workers: 2
seed: 1000
log_freq: 50
save_freq: 300

wandb:
  enable: false
