"""benchmarks/rolling_ball_reach_bound.py: the straight-line bound on unreachable rolling-ball episodes."""

import math
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))

import rolling_ball_reach_bound as bound


def test_a_tolerance_never_makes_more_episodes_unreachable_and_a_resting_ball_is_always_reachable():
    counts = bound.count_unreachable(30.0, "accelerate", 3, [0.0, 0.05, 1.0])
    assert 3 >= counts[0.0] >= counts[0.05] >= counts[1.0] == 0
    assert bound.count_unreachable(0.0, "constant", 2, [0.0]) == {0.0: 0}


def test_which_fast_balls_on_an_incline_are_out_of_reach():
    """Accelerating from 30 cm/s: seed 500040 (15.0 degrees; the expert misses it) stays more than 10 cm from
    any straight-line move at 1 m/s and 5 m/s^2, seed 500007 (14.6 degrees) is out of touch but within 10 cm,
    seed 500000 (7.3 degrees) can be touched."""
    gym_env, env = bound.make_env(30.0, "accelerate")
    expected = {500040: (True, True), 500007: (True, False), 500000: (False, False)}
    found = {}
    for seed in expected:
        env.reset(seed=seed)
        found[seed] = (bound.unreachable(env, 0.0), bound.unreachable(env, 0.1))
    gym_env.close()
    assert found == expected


def test_the_whole_hand_reaches_further_than_its_tcp():
    """The hand's parts around the TCP: a ball resting against the fingertips needs no move, one level with the
    TCP 20 cm out needs 20 cm less the palm's reach (10.3 cm) and the ball's radius, one far below needs the
    drop to the fingertips; and no move is faster than from rest without braking (the caps' bang-bang)."""
    radius = 0.032
    assert bound.distance_to_touch_by_hand(np.array([0.0, 0.0, -0.003 - radius]), radius) == 0.0
    palm_reach = math.hypot(0.023, 0.1)
    level = bound.distance_to_touch_by_hand(np.array([0.2, 0.0, 0.06]), radius)  # at the palm's height
    assert math.isclose(level, 0.2 - palm_reach - radius)
    below = bound.distance_to_touch_by_hand(np.array([0.0, 0.0, -0.5]), radius)
    assert math.isclose(below, 0.5 - 0.003 - radius)
    assert bound.min_time_to_pass_s(0.05, 1.0, 5.0) == math.sqrt(2 * 0.05 / 5.0)  # still accelerating
    assert math.isclose(bound.min_time_to_pass_s(1.0, 1.0, 5.0), 1.0 + 0.1)
    # every episode of a small cell is touchable by the whole hand whenever its TCP can touch the ball
    touch = bound.count_unreachable(30.0, "accelerate", 3, [0.0])[0.0]
    assert bound.count_untouchable_by_hand(30.0, "accelerate", 3, [(1.0, 5.0)]) <= [touch]


def test_the_joint_bound_reaches_what_the_joints_cover_and_nothing_before_the_latency():
    """joint_reach_rad is the bang-bang reach from rest; the hand-ball distance is MuJoCo's for the hand's boxes
    (a ball 20 cm below the TCP is about 20 cm less its radius away, one pressed 1 cm into the palm between the open
    fingers overlaps it); a resting ball in front of the hand is touchable within the joint limits, the same ball
    with a latency longer than the bound's horizon is not."""
    speed, accel = np.array([2.0, 1.0]), np.array([10.0, 10.0])
    np.testing.assert_allclose(bound.joint_reach_rad(0.1, speed, accel), [0.05, 0.05])  # both still accelerating
    np.testing.assert_allclose(bound.joint_reach_rad(1.0, speed, accel), [2.0 - 0.2, 1.0 - 0.05])
    assert bound.joint_reach_rad(-1.0, speed, accel).tolist() == [0.0, 0.0]
    assert math.isclose(bound.min_time_inverse_m(bound.min_time_to_pass_s(0.7, 1.0, 5.0), 1.0, 5.0), 0.7)

    gym_env, env = bound.make_env(0.0, "constant")
    env.reset(seed=500000)
    distance = bound.HandBallDistance(env)
    q = distance.data.qpos[distance._qpos].copy()
    distance(q)
    tcp = distance.tcp.copy()
    distance.place_ball(tcp + np.array([0.0, 0.0, -0.2]))
    assert math.isclose(distance(q), 0.2 - 0.032, abs_tol=4e-3)
    distance.place_ball(tcp + np.array([0.0, 0.0, 0.0434 + 0.032 - 0.01]))  # palm face 4.34 cm above the TCP
    assert distance(q) < 0.0 and distance.tilt_rad < math.radians(1)
    assert not bound.untouchable_by_joints(env, starts=2, ee_caps=True, max_tilt_deg=5.0)
    env.latency_queue.latency_s = bound.HORIZON_S + 1.0
    assert bound.untouchable_by_joints(env, starts=2, ee_caps=True, max_tilt_deg=5.0)
    gym_env.close()
