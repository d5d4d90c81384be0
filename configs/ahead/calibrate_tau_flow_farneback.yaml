# lerobot-ahead-calibrate --config_path=configs/ahead/calibrate_tau_flow_farneback.yaml
# tau_flow: 99th percentile of per-token |V| on the static scene, robot holding still (Appendix A).
# For motion features from OpenCV Farneback flow (--policy.motion_estimator=farneback): 4.74 px/s measured
# (2026-12-24), against 3.07 for DIS fast, which sees the belt at a seventh of its speed (docs/ahead.md).
what: tau_flow
env_type: dyn_conveyor
episodes: 8
frames: 30
camera_noise_std: 0.0
estimator: farneback
seed: 90000
out: outputs/calibration/tau_flow_farneback.json
