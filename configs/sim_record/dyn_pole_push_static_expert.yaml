# Expert demonstrations for training the frozen VLA (issue "frozen VLA"; paper Section 3: the VLA
# knows static scenes only). Run:
#   lerobot-ahead-sim-record --config_path=configs/sim_record/dyn_pole_push_static_expert.yaml
# Seeds 0..(attempts-1) are training seeds; evaluation uses seeds >= 100000.
env:
  type: dyn_pole_push
  speed_cm_s: 0.0  # static scene: the frozen VLA is trained on static demonstrations only (paper Section 3)
  latency_ms: 158.0
  regime: constant
dataset:
  repo_id: local/dyn_pole_push_static_expert
  root: data/dyn_pole_push_static_expert
  video: true
episodes: 200
seed: 0
keep_failed: false
