"""The five physical xArm 7 tasks as LeRobot env types, and their success criteria on the twin."""

import math

import gymnasium as gym
import numpy as np
import pytest
from lerobot.envs.factory import make_env, make_env_config
from lerobot.envs.utils import preprocess_observation
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_ahead.envs.xarm_tasks import XARM_TASKS
from lerobot_ahead.envs.xarm_tasks.task import Outcome
from lerobot_ahead.robots.xarm7.geometry import rpy_to_matrix
from lerobot_ahead.robots.xarm7.twin import XArm7Twin
from lerobot_ahead.robots.xarm7.twin_options import TwinOptions
from lerobot_ahead.sim.xarm7 import PADDLE_BLADE_CENTER_Z_M, XARM7_HOME_Q, net_frame

TASKS = sorted(XARM_TASKS)


def make(env_type: str, **overrides) -> gym.Env:
    config = make_env_config(env_type, **overrides)
    return gym.make(f"{config.package_name}/{config.task}", disable_env_checker=True, **config.gym_kwargs)


def hold_action(observation: dict) -> np.ndarray:
    return np.concatenate([observation["agent_pos"][:7], [1.0]])


# ------------------------------------------------------------------------------------------ env types
@pytest.mark.parametrize("env_type", TASKS)
def test_each_env_type_resets_and_steps_in_its_declared_spaces(env_type):
    config = make_env_config(env_type)
    assert config.features[ACTION].shape == (8,) and config.features["agent_pos"].shape == (14,)
    env = make(env_type)
    try:
        observation, info = env.reset(seed=0)
        assert env.observation_space.contains(observation) and info["is_success"] is False
        assert env.action_space.shape == (8,) and env.unwrapped.task == XARM_TASKS[env_type].spec.task_description
        for _ in range(3):
            observation, reward, terminated, truncated, info = env.step(hold_action(observation))
        assert env.observation_space.contains(observation) and reward == 0.0 and not (terminated or truncated)
        assert env.spec.max_episode_steps == XARM_TASKS[env_type].spec.episode_length
    finally:
        env.close()


def test_a_seed_reproduces_an_episode_and_another_seed_changes_it():
    def run(seed: int) -> tuple[np.ndarray, np.ndarray]:
        env = make("xarm_box_on_conveyor", latency_ms=0.0)
        observation, _ = env.reset(seed=seed)
        target = hold_action(observation)
        states = []
        for k in range(8):
            target[0] = 0.03 * k
            observation, *_ = env.step(target)
            states.append(observation["agent_pos"])
        frame = observation["pixels"]["front"]
        env.close()
        return np.array(states), frame

    (states_a, frame_a), (states_b, frame_b), (_, frame_c) = run(5), run(5), run(6)
    assert np.array_equal(states_a, states_b) and np.array_equal(frame_a, frame_b)
    assert not np.array_equal(frame_a, frame_c)
    assert states_a[-1][0] == pytest.approx(0.21, abs=0.03)  # the arm followed the commands


def test_latency_delays_the_action_and_ee_mode_takes_poses():
    env = make("xarm_rolling_ball", control_mode="ee", latency_ms=158.0)
    try:
        assert env.action_space.shape == (7,)
        observation, _ = env.reset(seed=1)
        start = observation["agent_pos"][7:13].copy()
        target = np.concatenate([start[:3] - np.array([0.0, 0.0, 0.05]), start[3:], [1.0]])
        heights = []
        for _ in range(8):
            observation, *_ = env.step(target)
            heights.append(observation["agent_pos"][9])
        assert heights[3] == pytest.approx(start[2], abs=1e-3)  # 158 ms = 4.7 periods: still where it was
        assert heights[-1] < start[2] - 0.02
    finally:
        env.close()


def test_configs_validate_speeds_and_lerobots_env_factory_maps_the_features():
    assert make_env_config("xarm_conveyor_to_box", speed_cm_s=15.0).speed_cm_s == 15.0
    with pytest.raises(ValueError, match=r"0\.0, 5\.0, 10\.0"):
        make_env_config("xarm_conveyor_to_box", speed_cm_s=7.0)
    with pytest.raises(ValueError, match="no speed"):
        make_env_config("xarm_ballistic_catch", speed_cm_s=10.0)
    assert make_env_config("xarm_paddle_projectile", control_mode="ee").features[ACTION].shape == (7,)
    envs = make_env(make_env_config("xarm_conveyor_to_box", speed_cm_s=0.0), n_envs=1)
    vector_env = envs["xarm_conveyor_to_box"][0]
    try:
        observation, _ = vector_env.reset(seed=[0])
        batch = preprocess_observation(observation)
        assert batch[OBS_STATE].shape == (1, 14) and batch["observation.images.front"].shape == (1, 3, 224, 224)
    finally:
        vector_env.close()


# ------------------------------------------------------------------------------------------ criteria
def twin_for(scene: str, seed: int = 0, **options) -> XArm7Twin:
    twin = XArm7Twin(TwinOptions(scene=scene, seed=seed, clock="external", rearm=False, **options))
    twin.enabled, _, _ = True, twin.set_mode(1), twin.set_state(0)
    return twin


def run_trial(twin: XArm7Twin, limit_s: float) -> Outcome:
    while not twin.task.done and twin.trial_time < limit_s:
        twin.advance(1 / 30)
    return twin.task.outcome


def put_point_at(twin: XArm7Twin, point_in_gripper: np.ndarray, world_point: np.ndarray, yaw: float = 0.0) -> None:
    """Teleport the arm, gripper pointing down, so a point of the gripper frame lands on ``world_point``."""
    rpy = np.array([math.pi, 0.0, yaw])
    tcp = world_point + rpy_to_matrix(rpy) @ (np.array([0.0, 0.0, twin.limits.tcp_offset_m]) - point_in_gripper)
    q = twin.kinematics.inverse(np.concatenate([tcp, rpy]), np.array(XARM7_HOME_Q))
    assert q is not None
    twin.teleport_arm(q)


def drop_ducky_in_box(twin: XArm7Twin) -> None:
    task = twin.task
    box = twin.data.xpos[task._box].copy()
    twin.data.qpos[task._ducky_qpos : task._ducky_qpos + 3] = box + np.array([0.0, 0.0, 0.06])
    twin.data.qvel[task._ducky_dof : task._ducky_dof + 6] = 0.0


@pytest.mark.parametrize("scene", ["xarm_conveyor_to_box", "xarm_box_on_conveyor"])
def test_conveyor_tasks_succeed_with_the_ducky_in_the_box_and_fail_without(scene):
    placed = twin_for(scene, speed_cm_s=25.0)
    drop_ducky_in_box(placed)
    assert run_trial(placed, 10.0) is Outcome.SUCCESS
    idle = twin_for(scene, speed_cm_s=25.0)
    assert run_trial(idle, 10.0) is Outcome.FAILURE and "workspace" in idle.task.reason
    still = twin_for(scene, speed_cm_s=0.0)  # the sweep's 0 cm/s point: judged once the ducky rests in the box
    drop_ducky_in_box(still)
    assert run_trial(still, 3.0) is Outcome.SUCCESS


def test_rolling_ball_succeeds_when_the_gripper_blocks_it_and_fails_at_the_table_edge():
    blocked = twin_for("xarm_rolling_ball", seed=0)
    trial = blocked.task.trial
    heading = np.array([math.cos(trial.heading), math.sin(trial.heading), 0.0])
    in_path = trial.start + 0.3 * heading
    put_point_at(blocked, np.array([0.0, 0.0, 0.172]), np.array([*in_path[:2], 0.05]), yaw=trial.heading + math.pi / 2)
    assert run_trial(blocked, 5.0) is Outcome.SUCCESS
    missed = twin_for("xarm_rolling_ball", seed=0)  # the arm stays in its ready pose above the table
    assert run_trial(missed, 15.0) is Outcome.FAILURE and "edge" in missed.task.reason


@pytest.mark.parametrize("scene", ["xarm_paddle_projectile", "xarm_ballistic_catch"])
def test_launcher_tasks_succeed_at_the_intercept_and_fail_when_the_robot_stays_put(scene):
    placed = twin_for(scene, seed=3)
    if scene == "xarm_ballistic_catch":
        center, rotation = net_frame()
        point = center - 0.03 * rotation[:, 2]  # a little inside the rim
    else:
        point = np.array([0.0, 0.0, PADDLE_BLADE_CENTER_Z_M])
    put_point_at(placed, point, placed.task.trial.crossing)
    assert run_trial(placed, 4.0) is Outcome.SUCCESS
    assert 20.0 < placed.task.trial.launch_angle_deg < 70.0 and 3.0 < placed.task.trial.launch_speed_m_s < 6.0
    idle = twin_for(scene, seed=3)
    assert run_trial(idle, 4.0) is Outcome.FAILURE and "without touching" in idle.task.reason


def test_a_ball_that_bounces_out_of_the_net_fails():
    twin = twin_for("xarm_ballistic_catch", seed=3)
    task = twin.task
    twin.advance(task.trial.launch_time_s + 0.05)
    net = twin.model.body("xarm_net").id
    inside = twin.data.xpos[net] - 0.05 * twin.data.xmat[net].reshape(3, 3)[:, 2]
    twin.data.qpos[task._ball_qpos : task._ball_qpos + 3] = inside
    twin.data.qvel[task._ball_dof : task._ball_dof + 3] = [0.0, 0.0, 0.0]
    task.first_contact_s = twin.trial_time  # it has touched the net
    twin.advance(1 / 30)
    assert not task.done
    twin.data.qpos[task._ball_qpos : task._ball_qpos + 3] = inside + np.array([0.0, 0.0, 0.4])  # out of the net
    twin.advance(1 / 30)
    assert task.outcome is Outcome.FAILURE and "bounced out" in task.reason
