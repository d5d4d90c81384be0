# AHEAD world-model stage around the VLA shipped on 2026-12-24 (checkpoints/minivla_static), trained from
# scratch on hand-held futures over the whole reach (configs/sim_record/dyn_conveyor_ahead_hold_*.yaml: the
# expert drives for 0-2 s, then holds while the belt carries the cup on; 5-25, 30 and 40 cm/s). Why: with a
# perfect prediction this VLA grasps 48 / 45% of the cups at 20 / 30 cm/s when the cup is shown 0.75 s ahead
# and the hand where it is (docs/ahead.md, "The ceiling"); these futures are that picture, where the expert's
# own futures teach the world model the demonstrations' arm (docs/ahead.md, "Futures with the hand held").
# One rollout step = 3 control steps (--policy.rollout_stride=3, dt = 0.1 s: K_train = 8 steps reach 0.8 s,
# K_max = 10 reach 1 s), the flow started at the previous latent, difference decoding, each training step
# conditioned on the model's own chain (as world_model_conveyor_bridge.yaml), the hand's tokens kept current
# at inference. Our addition to the paper's recipe; docs/ahead.md, "A world model on hand-held futures".
#   bash scripts/make_ahead_conveyor_data.sh record-hold && bash scripts/make_ahead_conveyor_data.sh encode-hold
#   bash scripts/train_ahead_conveyor.sh 1200 0 configs/ahead/world_model_conveyor_hold_full.yaml outputs/ahead_conveyor_hold_full
# Held out for benchmarks/ahead_prediction.py: the episodes whose index ends in 9.
dataset:
  repo_id: local/dyn_conveyor_ahead_hold_full_tokens
  root: data/dyn_conveyor_ahead_hold_full_tokens
  episodes: [0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 12, 13, 14, 15, 16, 17, 18, 20, 21, 22, 23, 24, 25, 26, 27, 28, 30, 31, 32, 33, 34, 35, 36, 37, 38, 40, 41, 42, 43, 44, 45, 46, 47, 48, 50, 51, 52, 53, 54, 55, 56, 57, 58, 60, 61, 62, 63, 64, 65, 66, 67, 68, 70, 71, 72, 73, 74, 75, 76, 77, 78, 80, 81, 82, 83, 84, 85, 86, 87, 88, 90, 91, 92, 93, 94, 95, 96, 97, 98, 100, 101, 102, 103, 104, 105, 106, 107, 108, 110, 111, 112, 113, 114, 115, 116, 117, 118, 120, 121, 122, 123, 124, 125, 126, 127, 128, 130, 131, 132, 133, 134, 135, 136, 137, 138, 140, 141, 142, 143, 144, 145, 146, 147, 148, 150, 151, 152, 153, 154, 155, 156, 157, 158]
policy:
  type: ahead
  backbone_path: checkpoints/minivla_static
  stage: world_model
  tau_flow: 3.07
  device: cpu
  push_to_hub: false
  encoder_layers: 2
  encoder_ff_dim: 512
  max_selected_tokens: 48
  rollout_stride: 3
  flow_source: previous_latent
  flow_source_noise: 0.1
  decoder_difference: true
  rollout_conditioning: own_samples
  keep_hand_tokens_radius: 2  # inference only: the spliced grid keeps the tokens around the hand current
  scheduler_warmup_steps: 50
  scheduler_decay_steps: 1200
output_dir: outputs/train/ahead_conveyor_hold_full_wm
job_name: ahead_conveyor_hold_full_wm
steps: 1200
batch_size: 8
num_workers: 2
seed: 2005
log_freq: 25
save_freq: 300
wandb:
  enable: false
