# Train the embedded VLA `minivla` on static-scene expert demonstrations only (paper Section 3: the
# frozen VLA grasps well when the world holds still and knows nothing about motion).
# Data: bash scripts/make_static_vla_data.sh   (4 scenes x 200 episodes, merged, then
#       observation.privileged.object_position exposed for the auxiliary localization loss)
# Run:  lerobot-train --config_path=configs/minivla/train_static.yaml
# Budget: about an hour on a 2-core CPU. The checkpoints/minivla_static shipped until 2026-12-18 was
# checkpoints/001600 of this run (50 min at 1.9 s/step here; the run was stopped there): LeRobot rescales the
# cosine schedule to --steps, so --steps=1600 would NOT reproduce it; run the config as is and take 001600.
dataset:
  repo_id: local/static_expert_4scenes_aux
  root: data/static_expert_4scenes_aux
policy:
  type: minivla
  device: cpu
  push_to_hub: false
  chunk_size: 8
  n_action_steps: 1
  dim_model: 128
  state_dims: [2, 3, 4]  # TCP z, yaw, gripper opening: x, y (and the joints) would let it copy the arm's motion
  n_encoder_layers: 4
  n_decoder_layers: 2
  object_position_key: observation.privileged.object_position  # training-only target (docs/minivla.md)
  object_position_loss_weight: 1.0
  scheduler_warmup_steps: 100
  scheduler_decay_steps: 2400
output_dir: outputs/train/minivla_static_aux
job_name: minivla_static
steps: 2400
batch_size: 32
num_workers: 2
seed: 1000
log_freq: 50
save_freq: 400

wandb:
  enable: false
