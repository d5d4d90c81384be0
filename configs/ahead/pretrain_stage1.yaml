# AHEAD world-model pretraining, curriculum stage 1 of 3 (paper Appendix A "Phase 2"): simple linear motion: Something-Something V2 and Bridge V2.
# Corpus pipeline per source (docs/corpora.md): lerobot-ahead-convert-corpus -> lerobot-ahead-enrich-motion
# (egocentric sources with --ego_motion=true) -> lerobot-ahead-cache-tokens; then merge the stage's sources
# with lerobot-edit-dataset --operation.type=merge into local/pretrain_stage1_tokens:
#   sources: local/ssv2_tokens, local/bridge_v2_tokens
# Run (GPU box; the paper uses 8xH100, batch 256, 200K steps in total over the three stages):
#   accelerate launch --multi_gpu --num_processes=8 $(which lerobot-train) --config_path=configs/ahead/pretrain_stage1.yaml
# Not available yet (issue "motion features" curriculum/weighting): the stage-3 per-sequence sampling weights
# (feature-distance factor 1-5 x source factor 1 egocentric / 3 fixed-camera); stage 3 here samples uniformly.
dataset:
  repo_id: local/pretrain_stage1_tokens
policy:
  type: ahead
  backbone_path: checkpoints/minivla_static
  stage: world_model
  tau_flow: 3.07
  device: cuda
  push_to_hub: false
  scheduler_warmup_steps: 2000
  scheduler_decay_steps: 200000
output_dir: outputs/train/ahead_pretrain_stage1
job_name: ahead_pretrain_stage1
steps: 60000
batch_size: 32  # x 8 GPUs = the paper's 256
num_workers: 8
seed: 3001
log_freq: 200
save_freq: 10000
wandb:
  enable: false
