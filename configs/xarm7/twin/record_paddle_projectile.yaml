# Dry run of configs/xarm7/record_paddle_projectile.yaml on the MuJoCo twin (no hardware): the same driver,
# guards, teleoperator and dataset, with the "mujoco" SDK backend, the lab scene of xarm_paddle_projectile and
# a scripted hand (hand=sway) moving the arm in teaching mode. Run:
#   lerobot-record --config_path=configs/xarm7/twin/record_paddle_projectile.yaml
# then replay the episode on a fresh twin:
#   lerobot-replay --robot.type=xarm7 --robot.sdk_backend=mujoco --robot.ip='replay?scene=xarm_paddle_projectile' \
#     --robot.cameras='{front: {type: xarm7_twin}}' --dataset.repo_id=local/twin_xarm7_paddle_projectile \
#     --dataset.root=data/twin_xarm7_paddle_projectile --dataset.episode=0
robot:
  type: xarm7
  sdk_backend: mujoco
  ip: twin?scene=xarm_paddle_projectile&hand=sway  # the twin's address: the teleoperator and the camera share it
  teach_mode: true
  control_mode: joint
  cameras:
    front:
      type: xarm7_twin  # renders the twin's tripod camera at 224 x 224
  image_size: [224, 224]
teleop:
  type: xarm7_kinesthetic
  sdk_backend: mujoco
  ip: twin?scene=xarm_paddle_projectile&hand=sway
  keyboard_gripper: false  # no keyboard needed on the twin
dataset:
  repo_id: local/twin_xarm7_paddle_projectile
  root: data/twin_xarm7_paddle_projectile
  single_task: "hit the flying ball away with the paddle"
  fps: 30
  num_episodes: 2
  episode_time_s: 5
  reset_time_s: 1
  push_to_hub: false
display_data: false
play_sounds: false
