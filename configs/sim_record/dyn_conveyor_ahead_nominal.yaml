# Moving-conveyor episodes for AHEAD's in-domain world-model training (paper Appendix A "Phase 3").
# Part of scripts/make_ahead_conveyor_data.sh; training seeds only (< 100000).
env:
  type: dyn_conveyor
  regime: constant
  # speed drawn per episode from the nominal 5-25 cm/s
  latency_ms: 158.0
dataset:
  repo_id: local/dyn_conveyor_ahead_nominal
  root: data/dyn_conveyor_ahead_nominal
  video: true
episodes: 60
seed: 0
keep_failed: true  # the world model learns the scene's motion; a missed grasp shows it too
