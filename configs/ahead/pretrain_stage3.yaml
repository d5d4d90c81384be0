# AHEAD world-model pretraining, curriculum stage 3 of 3 (paper Appendix A "Phase 2"): all sources (SSv2, EPIC-Kitchens, DROID, Bridge V2, CALVIN, OXE xArm).
# Corpus pipeline per source (docs/corpora.md): lerobot-ahead-convert-corpus -> lerobot-ahead-enrich-motion
# (egocentric sources with --ego_motion=true) -> lerobot-ahead-cache-tokens; then merge the stage's sources
# with lerobot-edit-dataset --operation.type=merge into local/pretrain_stage3_tokens:
#   sources: local/ssv2_tokens, local/epic_kitchens_tokens, local/droid_tokens, local/bridge_v2_tokens, local/calvin_tokens, local/oxe_xarm_tokens
# Run (GPU box; the paper uses 8xH100, batch 256, 200K steps in total over the three stages):
#   accelerate launch --multi_gpu --num_processes=8 $(which lerobot-train) --config_path=configs/ahead/pretrain_stage3.yaml
#   --policy.path=outputs/train/ahead_pretrain_stage2/checkpoints/last/pretrained_model
#   --policy.sampling_weights_path=meta/lerobot_ahead_sampling_weights.parquet
# (with --policy.path on the command line LeRobot takes the policy fields from that checkpoint plus the
# command line, not from the policy section below: the weights must be named on the command line.)
# Domain-similarity weighting: each episode's sampling weight = feature-distance factor 1-5 (Fréchet distance
# of its pooled VLA tokens to the nearest deployment distribution, Franka sim / xArm 7 lab, by rank percentile)
# x source factor (1 egocentric, 3 fixed camera). Compute it once, after the merge:
#   lerobot-ahead-curriculum-weights --config_path=configs/ahead/curriculum_weights_stage3.yaml
# which writes meta/lerobot_ahead_sampling_weights.parquet into the merged dataset; sampling_weights_path
# below is relative to the dataset root. lerobot-train samples frames uniformly (no sampler hook), so the
# world-model loss is importance-weighted by weight / episode length: in expectation the loss of drawing
# episodes with probability proportional to their weight (AheadWorldModel.world_model_losses).
# A later fine-tuning run from this checkpoint inherits the field: pass --policy.sampling_weights_path=null.
dataset:
  repo_id: local/pretrain_stage3_tokens
policy:
  type: ahead
  backbone_path: checkpoints/minivla_static
  stage: world_model
  tau_flow: 3.07
  sampling_weights_path: meta/lerobot_ahead_sampling_weights.parquet
  sampling_weights_normalize_length: true
  device: cuda
  push_to_hub: false
  scheduler_warmup_steps: 2000
  scheduler_decay_steps: 200000
output_dir: outputs/train/ahead_pretrain_stage3
job_name: ahead_pretrain_stage3
steps: 80000
batch_size: 32  # x 8 GPUs = the paper's 256
num_workers: 8
seed: 3003
log_freq: 200
save_freq: 10000
wandb:
  enable: false
