# Hand-held futures with the belt at rest, for AHEAD's world model (our addition; docs/ahead.md, "A world model
# on hand-held futures"): the whole-grid world model trained on moving belts only drew a moving cup on a
# static one (0 of 20 static). The expert drives until a time drawn per episode from [0, 4] s (the reach,
# the close and the start of the lift) and then holds. Part of scripts/make_ahead_conveyor_data.sh
# record-hold-mixed; training seeds only (< 100000; 49000-49999 is used by no other recording).
env:
  type: dyn_conveyor
  regime: constant
  speed_cm_s: 0.0
  latency_ms: 158.0
dataset:
  repo_id: local/dyn_conveyor_ahead_hold_static
  root: data/dyn_conveyor_ahead_hold_static
  video: true
episodes: 40
seed: 49000
keep_failed: true  # most episodes fail (the hand stops before the grasp or the hold): the scene is what counts
expert_hold_after_s: [0.0, 4.0]
