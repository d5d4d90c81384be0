# AHEAD world-model stage, the whole-grid world model (world_model_conveyor_hold_full_all_long.yaml) continued
# on the hand-held futures plus 40 at rest (scripts/make_ahead_conveyor_data.sh record-hold-mixed /
# encode-hold-mixed; episodes 160-199 are the belt at rest). Why: trained on moving belts only, it drew a
# moving cup on a static one (validation: 0 of 20 static; traced, the VLA read a resting cup 9 cm along
# the belt and closed beside it; docs/ahead.md, "A world model on hand-held futures"). Held out: index
# ending in 9, as before. Gentler peak (1.5e-4) since it continues a trained model:
#   lerobot-train --config_path=configs/ahead/world_model_conveyor_hold_mixed_all.yaml \
#     --policy.path=outputs/train/ahead_conveyor_hold_full_all_long/checkpoints/last/pretrained_model \
#     --policy.optimizer_lr=1.5e-4 --policy.scheduler_warmup_steps=30 --policy.scheduler_decay_steps=900
dataset:
  repo_id: local/dyn_conveyor_ahead_hold_mixed_tokens
  root: data/dyn_conveyor_ahead_hold_mixed_tokens
  episodes: [0, 1, 2, 3, 4, 5, 6, 7, 8, 10, 11, 12, 13, 14, 15, 16, 17, 18, 20, 21, 22, 23, 24, 25, 26, 27, 28, 30, 31, 32, 33, 34, 35, 36, 37, 38, 40, 41, 42, 43, 44, 45, 46, 47, 48, 50, 51, 52, 53, 54, 55, 56, 57, 58, 60, 61, 62, 63, 64, 65, 66, 67, 68, 70, 71, 72, 73, 74, 75, 76, 77, 78, 80, 81, 82, 83, 84, 85, 86, 87, 88, 90, 91, 92, 93, 94, 95, 96, 97, 98, 100, 101, 102, 103, 104, 105, 106, 107, 108, 110, 111, 112, 113, 114, 115, 116, 117, 118, 120, 121, 122, 123, 124, 125, 126, 127, 128, 130, 131, 132, 133, 134, 135, 136, 137, 138, 140, 141, 142, 143, 144, 145, 146, 147, 148, 150, 151, 152, 153, 154, 155, 156, 157, 158, 160, 161, 162, 163, 164, 165, 166, 167, 168, 170, 171, 172, 173, 174, 175, 176, 177, 178, 180, 181, 182, 183, 184, 185, 186, 187, 188, 190, 191, 192, 193, 194, 195, 196, 197, 198]
output_dir: outputs/train/ahead_conveyor_hold_mixed_all
job_name: ahead_conveyor_hold_mixed_all
steps: 900
batch_size: 8
num_workers: 2
seed: 2011
log_freq: 25
save_freq: 300
wandb:
  enable: false
