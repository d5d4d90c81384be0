# AHEAD fine-tuning on the ~200 in-lab xArm 7 trajectories (paper Appendix A "Phase 3": same MSE loss,
# 5 epochs, batch 64). Data: record with lerobot-record --robot.type=xarm7 (docs/xarm7_hardware.md), check
# with lerobot-ahead-convert-corpus --source=xarm7_lab --input=<recording> (it prints the enrich command),
# then lerobot-ahead-enrich-motion and lerobot-ahead-cache-tokens into local/xarm7_lab_tokens.
# steps = 5 epochs x frames / 64: set --steps and --policy.scheduler_decay_steps from the dataset's
# meta/info.json total_frames (e.g. 200 trajectories x 300 frames = 60000 frames -> 4688 steps).
# The policy comes from the pretrained checkpoint (LeRobot takes every policy field from --policy.path plus
# the command line, so this file has no policy section); the schedule is a command-line override:
#   lerobot-train --config_path=configs/ahead/finetune_xarm7_lab.yaml \
#     --policy.path=outputs/train/ahead_pretrain_stage3/checkpoints/last/pretrained_model \
#     --policy.stage=world_model --policy.scheduler_warmup_steps=200 --policy.scheduler_decay_steps=4688 \
#     --policy.sampling_weights_path=null   # the stage-3 curriculum weights belong to the pretraining corpus
# (tests/test_xarm7_ahead.py runs this pipeline end to end on a twin recording.)
dataset:
  repo_id: local/xarm7_lab_tokens
output_dir: outputs/train/ahead_xarm7_lab
job_name: ahead_xarm7_lab
steps: 4688
batch_size: 64
num_workers: 4
seed: 4000
log_freq: 100
save_freq: 1000
wandb:
  enable: false
