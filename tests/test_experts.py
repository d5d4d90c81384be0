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
