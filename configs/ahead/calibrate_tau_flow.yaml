# lerobot-ahead-calibrate --config_path=configs/ahead/calibrate_tau_flow.yaml
# tau_flow: 99th percentile of per-token |V| on the static scene, robot holding still (Appendix A).
what: tau_flow
env_type: dyn_conveyor
episodes: 8
frames: 30
camera_noise_std: 0.0
estimator: dis
seed: 90000
out: outputs/calibration/tau_flow.json
