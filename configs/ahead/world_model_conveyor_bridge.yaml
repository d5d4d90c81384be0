# AHEAD world-model stage on in-domain dyn_conveyor data with the flow of each rollout step started at the
# previous latent (--policy.flow_source=previous_latent, dynamics.py "The source") and difference decoding
# (--policy.decoder_difference=true): an unlearned field then predicts persistence, and training only has to
# add the change; each training step after the first is conditioned on the model's own sampled chain
# (--policy.rollout_conditioning=own_samples), as a rollout is. Otherwise world_model_conveyor.yaml (same
# data, held-out episodes, model size), trained 1200 steps (52 min here). The shipped checkpoints/ahead_conveyor:
#   bash scripts/train_ahead_conveyor.sh 1200 0 configs/ahead/world_model_conveyor_bridge.yaml
# (its keep_hand_tokens_radius was written into config.json after training; the field only acts at inference).
# The stage alone:  lerobot-train --config_path=configs/ahead/world_model_conveyor_bridge.yaml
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
  flow_source: previous_latent
  flow_source_noise: 0.1
  decoder_difference: true
  rollout_conditioning: own_samples
  keep_hand_tokens_radius: 2  # inference only: the spliced grid keeps the tokens around the hand current
  scheduler_warmup_steps: 50
  scheduler_decay_steps: 1200
output_dir: outputs/train/ahead_conveyor_bridge_wm
job_name: ahead_conveyor_bridge_wm
steps: 1200
batch_size: 8
num_workers: 2
seed: 2000
log_freq: 25
save_freq: 300
wandb:
  enable: false
