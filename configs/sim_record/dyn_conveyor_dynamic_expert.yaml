# Moving-conveyor expert episodes with the privileged ground-truth flow, for the world model's in-domain
# fine-tuning and for scoring motion estimators (paper Appendix A "Phase 3"; Appendix B). Run:
#   lerobot-ahead-sim-record --config_path=configs/sim_record/dyn_conveyor_dynamic_expert.yaml
env:
  type: dyn_conveyor
  regime: constant  # speed drawn per episode from the nominal 5-25 cm/s
  latency_ms: 158.0
  ground_truth_flow: true
dataset:
  repo_id: local/dyn_conveyor_dynamic_expert
  root: data/dyn_conveyor_dynamic_expert
  video: true
episodes: 200
seed: 0
keep_failed: false
