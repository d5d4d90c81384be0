# Moving-conveyor episodes for AHEAD's in-domain world-model training (paper Appendix A "Phase 3").
# Part of scripts/make_ahead_conveyor_data.sh; training seeds only (< 100000).
env:
  type: dyn_conveyor
  regime: accelerate
  # speed drawn per episode from the nominal 5-25 cm/s
  latency_ms: 158.0
dataset:
  repo_id: local/dyn_conveyor_ahead_accelerate
  root: data/dyn_conveyor_ahead_accelerate
  video: true
episodes: 30
seed: 40000
keep_failed: true  # the world model learns the scene's motion; a missed grasp shows it too
