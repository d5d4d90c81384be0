# The shipped minivla (2026-12-23): the checkpoint shipped on 2026-12-22 (checkpoints/minivla_static_2026_12_22)
# fine-tuned 900 steps on the four-scene static set re-recorded with the beam at the paper's fixed height
# (docs/minivla.md, "The shipped checkpoint"). Data (1400 episodes, conveyor / beam / pole push / rolling ball
# 200 clean + 150 jittered-start each, seeds 0.. and 30000..):
#   bash scripts/make_static_vla_votes_data.sh 200 150
# The policy comes from the checkpoint it starts from (LeRobot takes every policy field from --policy.path
# plus the command line, so this file has no policy section); lr, schedule and the height's own L1 are
# command-line overrides, as for configs/minivla/finetune_static_full.yaml:
#   lerobot-train --config_path=configs/minivla/finetune_static_fixed_beam.yaml \
#     --policy.path=checkpoints/minivla_static_2026_12_22 \
#     --policy.optimizer_lr=1e-4 --policy.scheduler_warmup_steps=50 --policy.scheduler_decay_steps=900 \
#     --policy.camera_height_loss_weight=5.0 --policy.push_to_hub=false
# (22 min here at 1.3 s/step.)
dataset:
  repo_id: local/static_votes_4scenes_rel
  root: data/static_votes_4scenes_rel
output_dir: outputs/train/minivla_static_fixed_beam
job_name: minivla_static_fixed_beam
steps: 900
batch_size: 32
num_workers: 2
seed: 1005
log_freq: 50
save_freq: 450
wandb:
  enable: false
