"""The privileged experts on episodes that once failed (benchmarks/expert_success.py measures the rates)."""

import math

import numpy as np
import pytest

from lerobot_ahead.envs.configs import DynBeamEnvConfig
from lerobot_ahead.experts.pick_expert import REACH_RADIUS_M, clamp_to_reach
from lerobot_ahead.scripts.drivers import ExpertDriver


def test_clamp_to_reach_keeps_the_radius_it_is_given():
    far = np.array([0.7, 0.4])
    assert math.hypot(*clamp_to_reach(far)) == REACH_RADIUS_M
    assert math.hypot(*clamp_to_reach(far, 0.78)) == 0.78
    inside = np.array([0.5, 0.1])
    np.testing.assert_array_equal(clamp_to_reach(inside), inside)


def test_a_slow_decelerating_cup_that_stops_just_out_of_the_moving_reach_is_grasped():
    """Beam, 5 cm/s decelerating, seed 500051: the cup comes to rest 0.765 m from the base, short of the
    meeting point and past the 0.76 m reach box for moving cups; the expert used to wait at the box's edge
    until the episode ended. (Seed 500066 was such an episode while the beam's height was drawn.)"""
    driver = ExpertDriver(DynBeamEnvConfig(speed_cm_s=5.0, regime="decelerate"))
    observation, _ = driver.reset(500051)
    done, info = False, {}
    while not done:
        observation, _, terminated, truncated, info = driver.step(driver.act(observation))
        done = terminated or truncated
    rest = driver.env.privileged_state().object_position
    driver.close()
    assert info["is_success"]
    assert math.hypot(rest[0], rest[1]) > REACH_RADIUS_M  # where it was lifted from: out of the moving reach


def test_a_cup_another_driver_has_grasped_is_lifted_from_where_it_is():
    """PickExpert.follow (DAgger labels): a fresh expert that finds the cup already grasped and risen lifts
    it on from that height with the fingers shut, instead of the approach's open fingers above the belt."""
    from lerobot_ahead.envs.configs import DynConveyorEnvConfig
    from lerobot_ahead.experts.pick_expert import Phase, PickExpert

    driver = ExpertDriver(DynConveyorEnvConfig(speed_cm_s=0.0))
    observation, _ = driver.reset(100)
    lifted_at = None
    for _ in range(300):
        observation, *_ = driver.step(driver.act(observation))
        if driver.expert.phase is Phase.LIFT and lifted_at is None:
            lifted_at = driver.env.privileged_state().tcp_position[2]
        if lifted_at is not None and driver.env.privileged_state().tcp_position[2] > lifted_at + 0.05:
            break
    env = driver.env
    height = env.privileged_state().tcp_position[2]
    assert env.success_tracker.grasped(env.data) and height > lifted_at + 0.05
    fresh = PickExpert()
    fresh.reset(env)
    assert fresh.act(env)[4] == 0.0  # without follow: open the fingers (the approach)
    fresh = PickExpert()
    fresh.reset(env)
    fresh.follow(env)
    action = fresh.act(env)
    driver.close()
    assert fresh.phase is Phase.LIFT and action[4] == 1.0
    assert action[2] > height - 0.01  # on up from the hand's height, not back down to the grasp


def _rolling_ball_driver(speed_cm_s: float, regime: str) -> ExpertDriver:
    from lerobot_ahead.envs.configs import DynRollingBallEnvConfig

    return ExpertDriver(DynRollingBallEnvConfig(speed_cm_s=speed_cm_s, regime=regime))


def test_the_rolling_ball_experts_simulated_reach_is_what_the_arm_does():
    """ball_expert.simulate_hand steps a copy of the env's controller as env.step does (latency included):
    its TCP reference is the env's to rounding, the measured TCP within 1 cm of it, the first time the
    hand counts as there within one control step of the measured one, and the straight-line bang-bang
    time at the end-effector caps (the plan's screening bound) never later than the simulated arrival."""
    from lerobot_ahead.experts.ball_expert import first_time_there, min_reach_time_s, simulate_hand

    driver = _rolling_ball_driver(10.0, "constant")  # a slow ball: the hand settles before it comes
    observation, _ = driver.reset(500000)
    env, expert = driver.env, driver.expert
    action = expert.act(env)
    goal, start = action[:3].astype(float), env.privileged_state().tcp_position.copy()
    predicted = simulate_hand(env, goal, float(action[3]), 1.5)
    reference, measured = [], []
    for _ in range(len(predicted)):
        observation, _, terminated, truncated, _ = driver.step(driver.act(observation))
        reference.append(env.controller.tcp_pose()[0])
        measured.append(env.privileged_state().tcp_position.copy())
        if terminated or truncated:
            break
    driver.close()
    reference, measured = np.array(reference), np.array(measured)
    np.testing.assert_allclose(predicted[: len(reference)], reference, atol=1e-6)
    assert np.linalg.norm(measured - reference, axis=1).max() < 0.01
    dt, limits = env.control_dt, env.controller.limits
    arrival = first_time_there(predicted, goal, dt)
    assert 0.3 < arrival < 1.2
    assert abs(first_time_there(measured, goal, dt) - arrival) <= dt + 1e-9
    distance = float(np.linalg.norm(goal - start)) - 0.03 * math.sqrt(2)
    bound = min_reach_time_s(distance, limits.ee_speed_max_m_s, limits.ee_accel_max_m_s2)
    assert env.latency_queue.latency_s + bound <= arrival


def test_a_fast_ball_on_a_steep_incline_the_old_reach_model_called_late_is_stopped():
    """Accelerating from 30 cm/s down a 12.9 degree incline, seed 500006: the linear reach model
    (0.1 s + 1.4 s/m) found no point in time either, its least late point was behind the ball and the hand
    missed it; by the simulated reach the plan is at most two control steps late, and the ball runs into
    the fingers."""
    driver = _rolling_ball_driver(30.0, "accelerate")
    observation, _ = driver.reset(500006)
    slack = driver.expert.plan_slack_s
    done, info = False, {}
    while not done:
        observation, _, terminated, truncated, info = driver.step(driver.act(observation))
        done = terminated or truncated
    driver.close()
    assert slack > -0.07
    assert info["is_success"]


@pytest.mark.parametrize(("env_type", "regime"), [("dyn_rolling_ball", "accelerate"), ("dyn_conveyor", "constant")])
def test_a_physics_copy_takes_the_envs_course_and_leaves_it_untouched(env_type, regime):
    """DynamicSceneEnv.physics_copy: stepping the copy does not move the env; the env then stepped with the same
    actions ends where the copy did (object, belt, arm, time, success), and a copy refuses a reset."""
    from lerobot.envs.configs import EnvConfig

    driver = ExpertDriver(EnvConfig.get_choice_class(env_type)(speed_cm_s=20.0, regime=regime))
    observation, _ = driver.reset(500001)
    env = driver.env
    before = env.data.qpos.copy()
    twin = env.physics_copy()
    actions = [driver.act(observation)] * 20
    for action in actions:
        twin_observation, _, _, _, twin_info = twin.step(action)
    assert set(twin_observation) == {"agent_pos"}  # renders nothing
    np.testing.assert_array_equal(env.data.qpos, before)
    assert env.data.time == 0.0
    for action in actions:
        observation, _, _, _, info = env.step(action)
    np.testing.assert_array_equal(env.data.qpos, twin.data.qpos)
    assert env.data.time == twin.data.time and info == twin_info
    with pytest.raises(RuntimeError, match="cannot be reset"):
        twin.reset(seed=1)
    driver.close()


def _run(driver: ExpertDriver, seed: int) -> bool:
    observation, _ = driver.reset(seed)
    done, info = False, {}
    while not done:
        observation, _, terminated, truncated, info = driver.step(driver.act(observation))
        done = terminated or truncated
    return bool(info["is_success"])


def test_a_late_plan_whose_copied_ball_rolls_on_is_replaced_by_a_searched_one(monkeypatch: pytest.MonkeyPatch):
    """Seed 500002, accelerating from 30 cm/s down a 12.8 degree incline: the least late blocking point is 0.1 s
    late and its ball, in a physics copy and in the episode, rolls past the hand; the search finds a schedule
    that stops the copied ball, and the episode's ball stops too. Without the search (both stages) the episode
    fails."""
    from lerobot_ahead.experts import ball_expert

    driver = _rolling_ball_driver(30.0, "accelerate")
    assert _run(driver, 500002)
    expert = driver.expert
    assert expert.plan_slack_s < 0 and expert.search_found
    assert 0 < expert.search_rollouts <= ball_expert.SEARCH_ROLLOUTS
    assert expert.schedule.switch_s > 0 and not np.array_equal(expert.schedule.aim, expert.schedule.block)
    monkeypatch.setattr(ball_expert, "SEARCH_ROLLOUTS", 0)
    monkeypatch.setattr(ball_expert, "REFINE_ROUNDS", 0)
    assert not _run(driver, 500002)
    assert not driver.expert.search_found and driver.expert.schedule.switch_s == 0.0
    assert driver.expert.search_touches == 0
    driver.close()


def test_the_searchs_second_stage_steers_the_hand_onto_a_ball_the_random_schedules_miss(monkeypatch):
    """Seed 500084, accelerating from 30 cm/s down a 13.8 degree incline: none of the 500 random schedules stops
    the copied ball (here skipped); the cross-entropy search over knot schedules, scored by how close the hand
    comes, finds one that overlaps and stops it within two rounds, and the episode follows it to a stopped ball."""
    from lerobot_ahead.experts import ball_expert

    monkeypatch.setattr(ball_expert, "SEARCH_ROLLOUTS", 0)
    driver = _rolling_ball_driver(30.0, "accelerate")
    assert _run(driver, 500084)
    expert = driver.expert
    assert isinstance(expert.schedule, ball_expert.KnotSchedule) and expert.search_found
    assert expert.search_rollouts <= 2 * ball_expert.REFINE_POPULATION and expert.search_min_gap_m < 0.0
    np.testing.assert_allclose(expert.schedule.target_at(expert.schedule.times[1]), expert.schedule.targets[1])
    driver.close()


def test_a_conveyor_cup_the_first_plan_loses_is_held_with_a_hurried_re_plan(monkeypatch):
    """Accelerating from 40 cm/s, seed 700000: the first plan meets the cup too near the belt's end and loses it in
    the physics copy; the first of PLAN_VARIANTS (settling time 0) meets it earlier, holds it in its copy and in the
    episode. Without the variants the episode fails."""
    from lerobot.envs.configs import EnvConfig

    from lerobot_ahead.experts import pick_expert

    driver = ExpertDriver(EnvConfig.get_choice_class("dyn_conveyor")(speed_cm_s=40.0, regime="accelerate"))
    assert _run(driver, 700000)
    assert driver.expert.plan_variant == 0 and driver.expert.variants_tried == 1
    assert driver.expert.settle_s == pick_expert.PLAN_VARIANTS[0][1]
    monkeypatch.setattr(pick_expert, "PLAN_VARIANTS", ())
    assert not _run(driver, 700000)
    assert driver.expert.plan_variant is None and driver.expert.settle_s == pick_expert.SETTLE_S
    driver.close()


def test_the_pick_trial_plays_to_the_configured_episode_length():
    """`--env.episode_length` reaches the env the expert sees, and the pick expert's trial in a physics copy plays
    to it: the same planned grasp holds its cup within the scene's 300 steps and cannot within 60 (the hold alone
    takes 3 s = 90 steps)."""
    from lerobot_ahead.envs.configs import DynConveyorEnvConfig

    for episode_length, holds in ((None, True), (60, False)):
        driver = ExpertDriver(DynConveyorEnvConfig(speed_cm_s=20.0, episode_length=episode_length))
        driver.reset(500001)
        assert driver.env.episode_length == (episode_length or 300) == driver.gym_env.spec.max_episode_steps
        assert driver.expert.holds_in_copy(driver.env) is holds
        driver.close()


def test_an_env_built_with_a_non_positive_episode_length_is_refused():
    from lerobot_ahead.envs.dynamic_scene_env import DynamicSceneEnv
    from lerobot_ahead.envs.scenes import SCENES

    with pytest.raises(ValueError, match="episode_length=0 must be a positive"):
        DynamicSceneEnv(SCENES["dyn_conveyor"](), episode_length=0)
