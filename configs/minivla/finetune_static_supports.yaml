# The minivla shipped 2026-12-21 to 2026-12-22 (then replaced by finetune_static_full.yaml: the same start on
# all 1400 episodes), fine-tuned on the scenes whose supports show their height (2026-12-21: the conveyor's
# housing and the beam's posts, docs/minivla.md "Supports that show their height"). Data (53 min here):
#   STATIC_VLA_BUILD=0 STATIC_VLA_SCENES="dyn_conveyor dyn_beam" bash scripts/make_static_vla_votes_data.sh 150 100
#   STATIC_VLA_BUILD=0 STATIC_VLA_SCENES="dyn_pole_push dyn_rolling_ball" bash scripts/make_static_vla_votes_data.sh 60 40
#   bash -c 'source scripts/static_vla_data_lib.sh && build_training_set static_votes_supports_4scenes expert jitter'
# The policy comes from the checkpoint it starts from (LeRobot takes every policy field from --policy.path
# plus the command line, so this file has no policy section); lr, schedule and the height's own L1 are
# command-line overrides:
#   lerobot-train --config_path=configs/minivla/finetune_static_supports.yaml \
#     --policy.path=<the checkpoint before, e.g. checkpoints/minivla_static at commit 9fcc62e> \
#     --policy.optimizer_lr=1e-4 --policy.scheduler_warmup_steps=50 --policy.scheduler_decay_steps=700 \
#     --policy.camera_height_loss_weight=5.0 --policy.push_to_hub=false
dataset:
  repo_id: local/static_votes_supports_4scenes_rel
  root: data/static_votes_supports_4scenes_rel
output_dir: outputs/train/minivla_static_supports_ft
job_name: minivla_static_supports_ft
steps: 700
batch_size: 32
num_workers: 2
seed: 1003
log_freq: 50
save_freq: 350
wandb:
  enable: false
