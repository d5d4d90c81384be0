# Moving-conveyor episodes whose arm stops at a random point of the expert's reach and holds there while the
# cup moves on (--expert_hold_after_s: lerobot_ahead/scripts/drivers.py HoldingExpertDriver): futures of the
# moving object with the hand held, for AHEAD's world model (our addition; docs/ahead.md, "Futures with the
# hand held"). Training seeds only (< 100000; 45000.. is used by no other recording).
#   lerobot-ahead-sim-record --config_path=configs/sim_record/dyn_conveyor_ahead_hold.yaml
env:
  type: dyn_conveyor
  regime: constant
  # speed drawn per episode from the nominal 5-25 cm/s
  latency_ms: 158.0
dataset:
  repo_id: local/dyn_conveyor_ahead_hold
  root: data/dyn_conveyor_ahead_hold
  video: true
episodes: 60
seed: 45000
keep_failed: true  # nearly every episode fails (the hand stops before the grasp): the motion is what counts
expert_hold_after_s: [0.2, 2.0]
