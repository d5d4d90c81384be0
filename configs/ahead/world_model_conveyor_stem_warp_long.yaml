# world_model_conveyor_stem_warp.yaml's checkpoint continued 500 steps with the same recipe (no action term).
# Why: its reconstruction was still falling at 1200 x 8 (a quarter epoch), and it is the first world model here
# that uses its motion (docs/ahead.md, "The stem cut").
#   .venv/bin/lerobot-train --config_path=configs/ahead/world_model_conveyor_stem_warp_long.yaml \
#     --policy.path=outputs/train/ahead_conveyor_stem_warp_wm/checkpoints/last/pretrained_model \
#     --policy.scheduler_warmup_steps=20 --policy.scheduler_decay_steps=500
dataset:
  repo_id: local/dyn_conveyor_ahead_hold_mixed_farneback_stem_tokens
  root: data/dyn_conveyor_ahead_hold_mixed_farneback_stem_tokens
  episodes: [0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 12, 13, 14, 15, 16, 17, 18, 20, 21, 22, 23, 24, 25, 26, 27, 28, 30, 31, 32, 33, 34, 35, 36, 37, 38, 40, 41, 42, 43, 44, 45, 46, 47, 48, 50, 51, 52, 53, 54, 55, 56, 57, 58, 60, 61, 62, 63, 64, 65, 66, 67, 68, 70, 71, 72, 73, 74, 75, 76, 77, 78, 80, 81, 82, 83, 84, 85, 86, 87, 88, 90, 91, 92, 93, 94, 95, 96, 97, 98, 100, 101, 102, 103, 104, 105, 106, 107, 108, 110, 111, 112, 113, 114, 115, 116, 117, 118, 120, 121, 122, 123, 124, 125, 126, 127, 128, 130, 131, 132, 133, 134, 135, 136, 137, 138, 140, 141, 142, 143, 144, 145, 146, 147, 148, 150, 151, 152, 153, 154, 155, 156, 157, 158, 160, 161, 162, 163, 164, 165, 166, 167, 168, 170, 171, 172, 173, 174, 175, 176, 177, 178, 180, 181, 182, 183, 184, 185, 186, 187, 188, 190, 191, 192, 193, 194, 195, 196, 197, 198]
policy:
  type: ahead
  backbone_path: checkpoints/minivla_static
  backbone_adapter: minivla_stem
  stage: world_model
  tau_flow: 4.74  # lerobot-ahead-calibrate --config_path=configs/ahead/calibrate_tau_flow_farneback.yaml
  motion_estimator: farneback
  motion_estimator_params: {}
  device: cpu
  push_to_hub: false
  encoder_layers: 2
  encoder_ff_dim: 512
  max_selected_tokens: 64
  rollout_stride: 3
  flow_source: previous_latent
  flow_source_noise: 0.1
  decoder_difference: true
  decoder_warp_proposal: true
  rollout_conditioning: own_samples
  still_hand_targets_cm: 1.0
  keep_hand_tokens_radius: null
  scheduler_warmup_steps: 20
  scheduler_decay_steps: 500
output_dir: outputs/train/ahead_conveyor_stem_warp_long
job_name: ahead_conveyor_stem_warp_long
steps: 500
batch_size: 8
num_workers: 2
seed: 2017
log_freq: 25
save_freq: 300
wandb:
  enable: false
