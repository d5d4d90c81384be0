# lerobot-ahead-calibrate --config_path=configs/ahead/calibrate_prediction_shrinkage.yaml --policy_path=<ahead checkpoint>
# prediction_shrinkage (our addition, not in the paper; docs/ahead.md "Shrinkage towards persistence"): per rollout
# step k the least-squares factor alpha_k in [0, 1] of v_t + alpha_k (v^_{t+k} - v_t), fitted on the checkpoint's
# training episodes (its train_config.json); written into the checkpoint's config.json (+ calibration.json).
what: prediction_shrinkage
dataset_repo_id: local/dyn_conveyor_ahead_tokens
dataset_root: data/dyn_conveyor_ahead_tokens
samples: 512
batch_size: 32
