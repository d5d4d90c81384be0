# AHEAD world-model stage on in-domain dyn_conveyor data (paper Appendix A "Phase 3" fine-tuning,
# Eq. pretrain-loss: flow matching + reconstruction over K_train = 8), around the frozen embedded VLA.
# Data: bash scripts/make_ahead_conveyor_data.sh record && bash scripts/make_ahead_conveyor_data.sh encode
# tau_flow: lerobot-ahead-calibrate --config_path=configs/ahead/calibrate_tau_flow.yaml (3.07 px/s measured)
# Run:  lerobot-train --config_path=configs/ahead/world_model_conveyor.yaml
# Held out for evaluation of prediction quality (benchmarks/ahead_prediction.py): episodes [9, 19, 29, 39, 49, 59, 69, 79, 89, 99, 109, 119]
# Paper schedule (3e-4 peak, cosine, 2K warmup, wd 1e-2, clip 1.0) scaled to a ~25-minute run on the 2-core CPU:
# warmup 50, 800 steps of batch 8, and a smaller encoder (2 layers, FFN 512; the paper's is 4 layers) with
# |S| capped at 48 (the paper reports 30-60). Paper-sized: drop the encoder_*/max_selected_tokens overrides.
dataset:
  repo_id: local/dyn_conveyor_ahead_tokens
  root: data/dyn_conveyor_ahead_tokens
  episodes: [0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 12, 13, 14, 15, 16, 17, 18, 20, 21, 22, 23, 24, 25, 26, 27, 28, 30, 31, 32, 33, 34, 35, 36, 37, 38, 40, 41, 42, 43, 44, 45, 46, 47, 48, 50, 51, 52, 53, 54, 55, 56, 57, 58, 60, 61, 62, 63, 64, 65, 66, 67, 68, 70, 71, 72, 73, 74, 75, 76, 77, 78, 80, 81, 82, 83, 84, 85, 86, 87, 88, 90, 91, 92, 93, 94, 95, 96, 97, 98, 100, 101, 102, 103, 104, 105, 106, 107, 108, 110, 111, 112, 113, 114, 115, 116, 117, 118]
policy:
  type: ahead
  backbone_path: checkpoints/minivla_static_2026_12_22
  stage: world_model
  tau_flow: 3.07
  device: cpu
  push_to_hub: false
  encoder_layers: 2
  encoder_ff_dim: 512
  max_selected_tokens: 48
  scheduler_warmup_steps: 50
  scheduler_decay_steps: 800
output_dir: outputs/train/ahead_conveyor_wm
job_name: ahead_conveyor_wm
steps: 800
batch_size: 8
num_workers: 1
seed: 2000
log_freq: 25
save_freq: 400
wandb:
  enable: false
