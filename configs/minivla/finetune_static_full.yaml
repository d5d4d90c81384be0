# The shipped minivla (2026-12-22): the 2026-12-18 checkpoint fine-tuned 900 steps on the full four-scene
# static set with visible supports (docs/minivla.md, "The shipped checkpoint"). Data (1400 episodes,
# conveyor / beam / pole push / rolling ball 200 clean + 150 jittered-start each, seeds 0.. and 30000..):
#   bash scripts/make_static_vla_votes_data.sh 200 150
# The policy comes from the checkpoint it starts from (LeRobot takes every policy field from --policy.path
# plus the command line, so this file has no policy section); lr, schedule and the height's own L1 are
# command-line overrides:
#   mkdir -p /tmp/minivla_before && git archive 9fcc62e checkpoints/minivla_static | tar -x -C /tmp/minivla_before
#   lerobot-train --config_path=configs/minivla/finetune_static_full.yaml \
#     --policy.path=/tmp/minivla_before/checkpoints/minivla_static \
#     --policy.optimizer_lr=1e-4 --policy.scheduler_warmup_steps=50 --policy.scheduler_decay_steps=900 \
#     --policy.camera_height_loss_weight=5.0 --policy.push_to_hub=false
# (51 min here at 2.1-5.6 s/step.) Static success, 100 episodes each: conveyor 87%, beam 76%, pole push 96%,
# rolling ball 94% (the 700-episode fine-tune before it, configs/minivla/finetune_static_supports.yaml:
# 92 / 74 / 97 / 82%, its rolling ball 8% of the frames against 15% here).
dataset:
  repo_id: local/static_votes_4scenes_rel
  root: data/static_votes_4scenes_rel
output_dir: outputs/train/minivla_static_ft_full
job_name: minivla_static_ft_full
steps: 900
batch_size: 32
num_workers: 2
seed: 1003
log_freq: 50
save_freq: 450
wandb:
  enable: false
