# lerobot-ahead-calibrate --config_path=configs/ahead/calibrate_tau_u.yaml --policy_path=<ahead checkpoint>
# tau_u: 90th percentile of the rollout uncertainty u_k on the training set (Section 4.3); written into
# the checkpoint's config.json (+ calibration.json).
what: tau_u
dataset_repo_id: local/dyn_conveyor_ahead_tokens
dataset_root: data/dyn_conveyor_ahead_tokens
samples: 512
batch_size: 32
