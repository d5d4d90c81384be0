"""Success exactly as the paper's Appendix B "Success Criteria"."""

import gymnasium as gym
import numpy as np

import lerobot_ahead  # noqa: F401
from lerobot_ahead.envs.configs import DynConveyorEnvConfig, DynRollingBallEnvConfig
from lerobot_ahead.envs.scene import PickAndHoldSuccess
from lerobot_ahead.experts import make_expert


def make(cfg):
    return gym.make(cfg.gym_id, disable_env_checker=True, **cfg.gym_kwargs)


def test_closing_on_empty_space_never_succeeds():
    env = make(DynConveyorEnvConfig(speed_cm_s=0.0, episode_length=120))
    env.reset(seed=1)
    state = env.unwrapped.privileged_state()
    # Close the hand above the table, away from the cup, and lift it.
    beside = state.object_position + np.array([0.0, 0.15, 0.12])
    for _ in range(120):
        _, _, terminated, truncated, info = env.step(np.array([*beside, state.tcp_yaw, 1.0], np.float32))
        assert not info["is_success"]
        if terminated or truncated:
            break
    env.close()


def test_static_pick_succeeds_only_after_the_three_second_hold():
    env = make(DynConveyorEnvConfig(speed_cm_s=0.0, latency_ms=0.0))
    env.reset(seed=3)
    scene_env = env.unwrapped
    expert = make_expert(scene_env)
    expert.reset(scene_env)
    first_held_step, success_step = None, None
    for step in range(300):
        _, reward, terminated, _, info = env.step(expert.act(scene_env))
        tracker: PickAndHoldSuccess = scene_env.success_tracker
        if first_held_step is None and tracker.held_for_s > 0:
            first_held_step = step
        if info["is_success"]:
            success_step = step
            assert terminated and reward == 1.0
            break
    assert first_held_step is not None and success_step is not None
    held_s = (success_step - first_held_step + 1) / 30
    assert 3.0 - 1e-6 <= held_s <= 3.0 + 1 / 30
    cup_bottom = scene_env.privileged_state().object_position[2] - 0.045
    assert cup_bottom >= scene_env.scene.support_height() + 0.10
    env.close()


def test_ball_that_never_touches_the_gripper_is_a_failure():
    env = make(DynRollingBallEnvConfig(speed_cm_s=30.0))
    env.reset(seed=0)
    state = env.unwrapped.privileged_state()
    away = np.array([0.3, 0.0, 0.45, state.tcp_yaw, 0.0], np.float32)
    for _ in range(150):
        _, _, terminated, truncated, info = env.step(away)
        if terminated or truncated:
            break
    assert terminated and not info["is_success"]  # the ball rolled out of the workspace
    env.close()


def test_blocking_the_ball_slows_it_and_succeeds():
    """The criterion's bookkeeping on an episode the expert blocks (its success rate is a benchmark)."""
    env = make(DynRollingBallEnvConfig(speed_cm_s=15.0))
    env.reset(seed=1000)
    scene_env = env.unwrapped
    expert = make_expert(scene_env)
    expert.reset(scene_env)
    for _ in range(150):
        _, _, terminated, truncated, info = env.step(expert.act(scene_env))
        if terminated or truncated:
            break
    tracker = scene_env.success_tracker
    assert info["is_success"] and tracker.contact_time_s is not None
    ball_velocity = scene_env.data.qvel[tracker.ball_dof_adr : tracker.ball_dof_adr + 3]
    speed_now = float(np.linalg.norm(ball_velocity))
    assert speed_now < tracker.drop_ratio * tracker.speed_before_contact
    env.close()


def test_resting_ball_pinned_from_above_succeeds_and_a_kicked_one_fails():
    """Static variant: the ball must stay within 1 cm of where the hand first touched it for 0.5 s."""
    env = make(DynRollingBallEnvConfig(speed_cm_s=0.0))
    env.reset(seed=500005)  # the old speed threshold failed this seed on contact jitter (moved 3 mm)
    scene_env = env.unwrapped
    expert = make_expert(scene_env)
    expert.reset(scene_env)
    for _ in range(300):
        _, _, terminated, truncated, info = env.step(expert.act(scene_env))
        if terminated or truncated:
            break
    tracker = scene_env.success_tracker
    assert info["is_success"] and tracker.contact_time_s is not None
    moved = np.linalg.norm(scene_env.data.xpos[tracker.ball_body] - tracker.position_at_contact)
    assert moved <= tracker.static_max_displacement_m

    env.reset(seed=500005)  # now sweep the low, open hand through the ball from the side
    ball = scene_env.privileged_state().object_position
    yaw = scene_env.privileged_state().tcp_yaw
    for step in range(300):
        y = ball[1] - 0.15 + 0.01 * step  # 30 cm/s sideways at the ball's centre height
        _, _, terminated, truncated, info = env.step(np.array([ball[0], y, ball[2], yaw, 1.0], np.float32))
        if terminated or truncated:
            break
    assert scene_env.success_tracker.contact_time_s is not None and not info["is_success"]
    env.close()
