"""The privileged experts on episodes that once failed (benchmarks/expert_success.py measures the rates)."""

import math

import numpy as np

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
    """Beam, 5 cm/s decelerating, seed 500066: the cup comes to rest 0.78 m from the base, short of the
    meeting point and past the 0.76 m reach box for moving cups; the expert used to wait at the box's edge
    until the episode ended."""
    driver = ExpertDriver(DynBeamEnvConfig(speed_cm_s=5.0, regime="decelerate"))
    observation, _ = driver.reset(500066)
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
