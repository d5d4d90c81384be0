# AHEAD fine-tuning on the ~200 in-lab xArm 7 trajectories (paper Appendix A "Phase 3": same MSE loss,
# 5 epochs, batch 64). Data: record with lerobot-record --robot.type=xarm7 (docs/xarm7_hardware.md), check
# with lerobot-ahead-convert-corpus --source=lab_xarm7, then lerobot-ahead-enrich-motion and
# lerobot-ahead-cache-tokens into local/xarm7_lab_tokens.
# steps = 5 epochs x frames / 64: set --steps from the dataset's meta/info.json total_frames
# (e.g. 200 trajectories x 300 frames = 60000 frames -> 4688 steps).
# Run:  lerobot-train --config_path=configs/ahead/finetune_xarm7_lab.yaml \
#         --policy.path=outputs/train/ahead_pretrain_stage3/checkpoints/last/pretrained_model --steps=<5 epochs> \
#         --policy.sampling_weights_path=null   # the stage-3 curriculum weights belong to the pretraining corpus
dataset:
  repo_id: local/xarm7_lab_tokens
policy:
  stage: world_model
  push_to_hub: false
  scheduler_warmup_steps: 200
  scheduler_decay_steps: 4688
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
