# Moving-conveyor episodes for AHEAD's in-domain world-model training (paper Appendix A "Phase 3").
# Part of scripts/make_ahead_conveyor_data.sh; training seeds only (< 100000).
env:
  type: dyn_conveyor
  regime: constant
  speed_cm_s: 40.0
  latency_ms: 158.0
dataset:
  repo_id: local/dyn_conveyor_ahead_40
  root: data/dyn_conveyor_ahead_40
  video: true
episodes: 15
seed: 30000
keep_failed: true  # the world model learns the scene's motion; a missed grasp shows it too
