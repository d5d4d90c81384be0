# AHEAD world-model stage on the hand-held futures (configs/sim_record/dyn_conveyor_ahead_hold.yaml; our
# addition, docs/ahead.md "Futures with the hand held"), continued from a stride-3 world model, so the policy
# settings come from that checkpoint and the command line:
#   lerobot-train --config_path=configs/ahead/world_model_conveyor_hold.yaml \
#     --policy.path=outputs/ahead_conveyor_bridge_stride3_900 --policy.rollout_stride=3 \
#     --policy.scheduler_warmup_steps=20 --policy.scheduler_decay_steps=300
# Held out for benchmarks/ahead_prediction.py: episodes 9, 19, 29, 39, 49, 59.
dataset:
  repo_id: local/dyn_conveyor_ahead_hold_tokens
  root: data/dyn_conveyor_ahead_hold_tokens
  episodes: [0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 12, 13, 14, 15, 16, 17, 18, 20, 21, 22, 23, 24, 25, 26, 27, 28, 30, 31, 32, 33, 34, 35, 36, 37, 38, 40, 41, 42, 43, 44, 45, 46, 47, 48, 50, 51, 52, 53, 54, 55, 56, 57, 58]
output_dir: outputs/train/ahead_conveyor_hold
job_name: ahead_conveyor_hold
steps: 300
batch_size: 8
num_workers: 1
seed: 2004
log_freq: 25
save_freq: 150
wandb:
  enable: false
