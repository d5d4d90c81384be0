# Lab demonstrations for xarm_paddle_projectile by kinesthetic teaching (paper Section 5 "Physical platform",
# Appendix A "Fine-tuning": ~200 in-lab xArm 7 trajectories; 40 per task x 5 tasks).
# Task (iii): ping-pong paddle clamped between the fingers; the launcher 2 m from the base, angle and speed varied by hand.
# The task string is the instruction the policy is conditioned on; keep it identical at rollout.
# Run (see docs/xarm7_hardware.md for the pre-flight checks):
#   lerobot-record --config_path=configs/xarm7/record_paddle_projectile.yaml --robot.ip=<box IP> --teleop.ip=<box IP> \
#     --dataset.repo_id=<hf user>/xarm7_paddle_projectile
# Dry run of the same protocol on the MuJoCo twin, no hardware: configs/xarm7/twin/record_paddle_projectile.yaml
robot:
  type: xarm7
  ip: 192.168.1.185  # the control box's address (printed on the box); override with --robot.ip
  teach_mode: true  # the human moves the arm (SDK mode 2); the driver commands only the gripper
  control_mode: joint
  cameras:
    front:  # Appendix B: one RealSense D435 on a tripod ~1.2 m from the base, RGB only
      type: intelrealsense
      serial_number_or_name: Intel RealSense D435
      width: 640
      height: 480
      fps: 30
      use_depth: false
  image_size: [224, 224]  # downsampled to the OpenVLA input
teleop:
  type: xarm7_kinesthetic
  ip: 192.168.1.185  # the same control box as --robot.ip
  keyboard_gripper: true  # the operator's hands are on the arm: right ctrl opens, left ctrl closes
dataset:
  repo_id: local/xarm7_paddle_projectile
  single_task: "hit the flying ball away with the paddle"
  fps: 30
  num_episodes: 40
  episode_time_s: 5
  reset_time_s: 20  # reset the scene (conveyor, launcher, ball) between episodes
  push_to_hub: false
display_data: false
