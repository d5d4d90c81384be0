# AHEAD world-model stage with a rollout step of 3 control steps (--policy.rollout_stride=3: frames t, t+3,
# ..., t+24, dt = 0.1 s; K_max = 10 steps reach 1 s ahead), continued from the world-model checkpoint of
# configs/ahead/world_model_conveyor.yaml. Why: with a perfect prediction the embedded VLA needs about
# 0.75 s of lead at 20 cm/s, more than K_max = 10 frames (docs/ahead.md, "The ceiling"). The policy comes
# from that checkpoint, so its settings are command-line overrides:
#   lerobot-train --config_path=configs/ahead/world_model_conveyor_stride3.yaml \
#     --policy.path=outputs/train/ahead_conveyor_wm/checkpoints/last/pretrained_model \
#     --policy.rollout_stride=3 --policy.scheduler_warmup_steps=20 --policy.scheduler_decay_steps=800
# Same training episodes as world_model_conveyor.yaml (held out: 9, 19, ..., 119).
dataset:
  repo_id: local/dyn_conveyor_ahead_tokens
  root: data/dyn_conveyor_ahead_tokens
  episodes: [0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 12, 13, 14, 15, 16, 17, 18, 20, 21, 22, 23, 24, 25, 26, 27, 28, 30, 31, 32, 33, 34, 35, 36, 37, 38, 40, 41, 42, 43, 44, 45, 46, 47, 48, 50, 51, 52, 53, 54, 55, 56, 57, 58, 60, 61, 62, 63, 64, 65, 66, 67, 68, 70, 71, 72, 73, 74, 75, 76, 77, 78, 80, 81, 82, 83, 84, 85, 86, 87, 88, 90, 91, 92, 93, 94, 95, 96, 97, 98, 100, 101, 102, 103, 104, 105, 106, 107, 108, 110, 111, 112, 113, 114, 115, 116, 117, 118]
output_dir: outputs/train/ahead_conveyor_wm_stride3
job_name: ahead_conveyor_wm_stride3
steps: 800
batch_size: 8
num_workers: 1
seed: 2003
log_freq: 25
save_freq: 400
wandb:
  enable: false
