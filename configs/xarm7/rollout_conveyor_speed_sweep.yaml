# Conveyor speed sensitivity (paper Table "physical", right half): 10 attempts per speed point at
# 0, 5, 10, 15, 20, 25 cm/s (the lab conveyor's settings; Appendix B), all in one session per method
# to control for between-session drift. Set the conveyor speed by hand, then run once per point:
#   for v in 0 5 10 15 20 25; do
#     lerobot-rollout --config_path=configs/xarm7/rollout_conveyor_speed_sweep.yaml --policy.path=<checkpoint> \
#       --robot.ip=<box IP> --dataset.repo_id=<hf user>/eval_xarm7_sweep_${v}cms
#   done
# The same sweep on the twin: lerobot-eval --env.type=xarm_conveyor_to_box --env.speed_cm_s=$v --eval.n_episodes=10
strategy:
  type: episodic
robot:
  type: xarm7
  ip: 192.168.1.185
  control_mode: joint
  cameras:
    front:
      type: intelrealsense
      serial_number_or_name: Intel RealSense D435
      width: 640
      height: 480
      fps: 30
      use_depth: false
  image_size: [224, 224]
dataset:
  repo_id: local/eval_xarm7_speed_sweep
  single_task: "pick the ducky off the moving conveyor and place it in the box"
  fps: 30
  num_episodes: 10
  episode_time_s: 15
  reset_time_s: 20
  push_to_hub: false
task: "pick the ducky off the moving conveyor and place it in the box"
fps: 30
display_data: false
