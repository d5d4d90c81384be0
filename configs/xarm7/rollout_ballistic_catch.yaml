# Physical evaluation of a policy on xarm_ballistic_catch (paper Section 5 and Table "physical": successes out of
# 30 attempts, judged by hand with Appendix B "Success Criteria / Physical tasks").
# Task (v): small soft net on the gripper; foam balls from the launcher 2 m away, angle and speed varied by hand.
# The episodic strategy records every attempt, so the outcome can be scored (and re-checked) later.
# Run (the policy is given on the command line: an AHEAD checkpoint fine-tuned with
# configs/ahead/finetune_xarm7_lab.yaml, or any LeRobot policy; tests/test_xarm7_ahead.py deploys one on the twin):
#   lerobot-rollout --config_path=configs/xarm7/rollout_ballistic_catch.yaml --policy.path=<checkpoint or hub id> \
#     --robot.ip=<box IP> --dataset.repo_id=<hf user>/eval_xarm7_ballistic_catch
# On the twin, evaluate with lerobot-eval instead (the success criterion is automatic there):
#   lerobot-eval --env.type=xarm_ballistic_catch --policy.path=<checkpoint> --eval.n_episodes=30 --eval.batch_size=1
strategy:
  type: episodic
robot:
  type: xarm7
  ip: 192.168.1.185
  control_mode: joint  # as recorded by kinesthetic teaching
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
  repo_id: local/eval_xarm7_ballistic_catch
  single_task: "catch the flying ball with the net"
  fps: 30
  num_episodes: 30
  episode_time_s: 5
  reset_time_s: 20
  push_to_hub: false
task: "catch the flying ball with the net"
fps: 30
display_data: false
