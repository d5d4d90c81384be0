# Stage 3 sampling weights (paper Appendix A "Training Protocol", Phase 2): feature-distance factor 1-5
# (Fréchet distance of each episode's pooled VLA tokens to the nearest deployment distribution, by rank
# percentile) x source factor (1 egocentric, 3 fixed camera), one row per episode of the merged dataset.
# Run once, after merging the stage's token caches into local/pretrain_stage3_tokens (docs/corpora.md):
#   lerobot-ahead-curriculum-weights --config_path=configs/ahead/curriculum_weights_stage3.yaml
# Writes $HF_LEROBOT_HOME/local/pretrain_stage3_tokens/meta/lerobot_ahead_sampling_weights.parquet (+ .json),
# which configs/ahead/pretrain_stage3.yaml trains with. A rerun with the same settings does nothing.
# The sources must be listed in the order they were merged (lerobot-edit-dataset keeps that order); each
# source's episode count and backbone fingerprint come from its own token cache (or give episodes: N).
dataset:
  repo_id: local/pretrain_stage3_tokens
sources:
  - {repo_id: local/ssv2_tokens, kind: egocentric}
  - {repo_id: local/epic_kitchens_tokens, kind: egocentric}
  - {repo_id: local/droid_tokens, kind: fixed_camera}
  - {repo_id: local/bridge_v2_tokens, kind: fixed_camera}
  - {repo_id: local/calvin_tokens, kind: fixed_camera}
  - {repo_id: local/oxe_xarm_tokens, kind: fixed_camera}
deployments:  # Franka in simulation (our dynamic scenes) and the xArm 7 lab recordings, as token caches
  - {repo_id: local/dyn_conveyor_ahead_tokens}
  - {repo_id: local/xarm7_lab_tokens}
feature_factor_range: [1.0, 5.0]
egocentric_factor: 1.0
fixed_camera_factor: 3.0
