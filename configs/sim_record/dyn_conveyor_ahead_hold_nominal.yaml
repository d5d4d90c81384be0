# Hand-held futures over the whole reach for AHEAD's world model (our addition; docs/ahead.md, "A world model
# on hand-held futures"): the expert drives until a time drawn per episode from [0, 2] s (0: the arm never
# leaves its start) and then holds, while the belt carries the cup on. Part of
# scripts/make_ahead_conveyor_data.sh record-hold; training seeds only (< 100000; 46000-48999 is used by no
# other recording).
env:
  type: dyn_conveyor
  regime: constant
  # speed drawn per episode from the nominal 5-25 cm/s
  latency_ms: 158.0
dataset:
  repo_id: local/dyn_conveyor_ahead_hold_nominal
  root: data/dyn_conveyor_ahead_hold_nominal
  video: true
episodes: 90
seed: 46000
keep_failed: true  # nearly every episode fails (the hand stops before the grasp): the motion is what counts
expert_hold_after_s: [0.0, 2.0]
