# AHEAD world-model stage, the whole-grid configuration of world_model_conveyor_hold_full_all.yaml trained at
# length: its 300-step checkpoint continued 1800 steps (every token selected, no hand kept current,
# still-hand targets and the action-space term as there; a new sampler seed so that the batches are not
# the first run's again). Why: the 300-step run was the first world model whose prediction gave the
# 2026-12-24 VLA a lead in closed loop (docs/ahead.md, "A world model on hand-held futures"), 0.09 epoch
# is a short test. Same data and held-out episodes (index ending in 9):
#   lerobot-train --config_path=configs/ahead/world_model_conveyor_hold_full_all_long.yaml \
#     --policy.path=outputs/train/ahead_conveyor_hold_full_all/checkpoints/last/pretrained_model \
#     --policy.scheduler_warmup_steps=50 --policy.scheduler_decay_steps=1800
# (the whole-grid fields and the two loss options are in that checkpoint's config.json already).
dataset:
  repo_id: local/dyn_conveyor_ahead_hold_full_tokens
  root: data/dyn_conveyor_ahead_hold_full_tokens
  episodes: [0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 12, 13, 14, 15, 16, 17, 18, 20, 21, 22, 23, 24, 25, 26, 27, 28, 30, 31, 32, 33, 34, 35, 36, 37, 38, 40, 41, 42, 43, 44, 45, 46, 47, 48, 50, 51, 52, 53, 54, 55, 56, 57, 58, 60, 61, 62, 63, 64, 65, 66, 67, 68, 70, 71, 72, 73, 74, 75, 76, 77, 78, 80, 81, 82, 83, 84, 85, 86, 87, 88, 90, 91, 92, 93, 94, 95, 96, 97, 98, 100, 101, 102, 103, 104, 105, 106, 107, 108, 110, 111, 112, 113, 114, 115, 116, 117, 118, 120, 121, 122, 123, 124, 125, 126, 127, 128, 130, 131, 132, 133, 134, 135, 136, 137, 138, 140, 141, 142, 143, 144, 145, 146, 147, 148, 150, 151, 152, 153, 154, 155, 156, 157, 158]
output_dir: outputs/train/ahead_conveyor_hold_full_all_long
job_name: ahead_conveyor_hold_full_all_long
steps: 1800
batch_size: 8
num_workers: 2
seed: 2010
log_freq: 25
save_freq: 300
wandb:
  enable: false
