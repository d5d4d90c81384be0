"""Pure tests of the xArm 7 safety guards (`lerobot_ahead/robots/xarm7/safety.py`), no SDK."""

import itertools
import math

import numpy as np
import pytest

from lerobot_ahead.robots.xarm7.config_xarm7 import XArm7Config
from lerobot_ahead.robots.xarm7.errors import UnsafeActionError
from lerobot_ahead.robots.xarm7.geometry import (
    matrix_to_rpy,
    rotation_between,
    rotation_exp,
    rotation_log,
    rpy_to_matrix,
)
from lerobot_ahead.robots.xarm7.safety import (
    XARM7_JOINT_LIMITS_DEG,
    JointLimitGuard,
    MotionCaps,
    StaleCommandWatchdog,
    WorkspaceBox,
    action_vector,
    cap_joint_step,
    cap_rotation_step,
    motion_scale,
)


class FakeClock:
    def __init__(self, now: float = 100.0):
        self.now = now

    def __call__(self) -> float:
        return self.now


def test_joint_limits_match_ufactory_spec_and_the_sdk_table():
    xarm_config = pytest.importorskip("xarm.core.config.x_config")
    robot = xarm_config.XCONF.Robot
    sdk_limits = robot.JOINT_LIMITS[robot.Axis.XARM7][robot.Type.XARM7_X4]
    for (lo, hi), (sdk_lo, sdk_hi) in zip(XARM7_JOINT_LIMITS_DEG, sdk_limits, strict=True):
        assert lo == pytest.approx(math.degrees(sdk_lo), abs=0.01)
        assert hi == pytest.approx(math.degrees(sdk_hi), abs=0.01)
    assert XARM7_JOINT_LIMITS_DEG[1] == (-118.0, 120.0) and XARM7_JOINT_LIMITS_DEG[3] == (-11.0, 225.0)


def test_default_box_is_the_papers_1_2_by_0_8_by_0_6_m_in_front_of_the_base():
    box = XArm7Config(ip="192.168.1.185").workspace_box()
    size = np.subtract(box.upper, box.lower)
    assert sorted(size.round(6).tolist()) == [0.6, 0.8, 1.2]
    centre = (np.add(box.upper, box.lower)) / 2
    assert centre[0] > 0 and centre[1] == pytest.approx(0.0)  # in front, centred laterally


def test_box_clip_violation_and_refusal():
    box = WorkspaceBox((0.1, -0.6, 0.05), (0.9, 0.6, 0.65))
    inside, outside = np.array([0.5, 0.0, 0.3]), np.array([0.5, 0.0, 0.95])
    assert box.violation(inside) == 0.0
    assert box.violation(outside) == pytest.approx(0.3)
    assert box.clip(outside).tolist() == [0.5, 0.0, 0.65]
    assert box.refuses(inside, outside)
    assert not box.refuses(inside, inside)
    # An arm already outside may move closer to the box, never further away.
    assert not box.refuses(np.array([0.5, 0.0, 1.0]), outside)
    assert box.refuses(np.array([0.5, 0.0, 0.9]), outside)
    assert box.controller_boundary_mm() == [900, 100, 600, -600, 650, 50]
    with pytest.raises(ValueError, match="lower < upper"):
        WorkspaceBox((0.5, 0.0, 0.0), (0.1, 1.0, 1.0))


def test_joint_guard_halts_motion_towards_a_limit_and_allows_moving_away():
    guard = JointLimitGuard.from_degrees(XARM7_JOINT_LIMITS_DEG, margin_deg=5.0)
    q = np.radians([0.0, 110.0, 0.0, 90.0, 0.0, 0.0, 0.0])
    assert guard.check(q, q + np.radians([10, 2, 10, 10, 10, 10, 10])) is None

    entering = q.copy()
    entering[1] = math.radians(116.0)  # J2 guard at 115 deg, limit 120 deg
    hit = guard.check(q, entering)
    assert hit is not None and hit.joint == 2
    assert "joint_2" in hit.describe() and "115.0" in hit.describe() and "120.0" in hit.describe()

    inside_band = entering
    deeper, back = inside_band.copy(), inside_band.copy()
    deeper[1], back[1] = math.radians(117.0), math.radians(115.5)
    assert guard.check(inside_band, deeper) is not None
    assert guard.check(inside_band, back) is None
    assert guard.check(inside_band, inside_band) is None  # standing still is not approaching

    low = q.copy()
    low[3] = math.radians(-7.0)  # J4 lower guard at -6 deg, limit -11 deg
    hit = guard.check(q, low)
    assert hit is not None and hit.joint == 4 and "-11.0" in hit.describe()


def test_action_vector_refuses_missing_non_numeric_and_non_finite_values():
    keys = ("a", "b")
    assert action_vector({"a": 1, "b": 2.5, "extra": 0}, keys).tolist() == [1.0, 2.5]
    with pytest.raises(UnsafeActionError, match=r"lacks \['b'\]"):
        action_vector({"a": 1.0}, keys)
    with pytest.raises(UnsafeActionError, match="numbers"):
        action_vector({"a": "left", "b": 0.0}, keys)
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(UnsafeActionError, match=r"non-finite values for \['b'\]"):
            action_vector({"a": 0.0, "b": bad}, keys)


def test_motion_scale_ramps_up_under_the_acceleration_cap_and_saturates_at_the_speed_cap():
    caps = MotionCaps(max_speed=0.5, max_acc=3.0, max_step=0.02, dt=1 / 30)
    target_step = np.array([0.05, 0.0, 0.0])
    velocity, speeds = np.zeros(3), []
    for _ in range(8):
        s = motion_scale(target_step, velocity, caps)
        velocity = s * target_step / caps.dt
        speeds.append(float(np.linalg.norm(velocity)))
    assert speeds[0] == pytest.approx(caps.max_acc * caps.dt)  # 0.1 m/s after one period
    assert all(b - a <= caps.max_acc * caps.dt + 1e-9 for a, b in itertools.pairwise(speeds))
    assert max(speeds) == pytest.approx(0.5)


def test_motion_scale_step_cap_and_commanded_stops():
    caps = MotionCaps(max_speed=100.0, max_acc=1e6, max_step=0.005, dt=1 / 30)
    assert motion_scale(np.array([0.02, 0.0, 0.0]), np.zeros(3), caps) == pytest.approx(0.25)
    assert motion_scale(np.zeros(3), np.array([0.4, 0.0, 0.0]), caps) == 1.0  # a stop is honoured
    slow = MotionCaps(max_speed=0.5, max_acc=3.0, max_step=0.02, dt=1 / 30)
    # Reversing at 0.3 m/s cannot respect 3 m/s^2: the step shrinks to zero, it never overshoots.
    assert motion_scale(np.array([-0.01, 0.0, 0.0]), np.array([0.3, 0.0, 0.0]), slow) == 0.0


def test_motion_scale_respects_every_cap_whenever_it_can():
    rng = np.random.default_rng(0)
    caps = MotionCaps(max_speed=0.5, max_acc=3.0, max_step=0.012, dt=1 / 30)
    for _ in range(500):
        step, v_prev = rng.normal(scale=0.02, size=3), rng.normal(scale=0.2, size=3)
        s = motion_scale(step, v_prev, caps)
        assert 0.0 <= s <= 1.0
        v = s * step / caps.dt
        assert np.linalg.norm(v) <= caps.max_speed + 1e-9
        assert np.linalg.norm(s * step) <= caps.max_step + 1e-9
        feasible = [t for t in np.linspace(0, 1, 201) if np.linalg.norm(t * step / caps.dt - v_prev) <= 0.1]
        if feasible and min(feasible) <= s:
            assert np.linalg.norm(v - v_prev) <= caps.max_acc * caps.dt + 1e-6


def test_rpy_convention_matches_scipy_extrinsic_xyz():
    rotation = pytest.importorskip("scipy.spatial.transform").Rotation
    rng = np.random.default_rng(1)
    for rpy in rng.uniform(-3.0, 3.0, size=(50, 3)) * np.array([1.0, 0.5, 1.0]):
        assert np.allclose(rpy_to_matrix(rpy), rotation.from_euler("xyz", rpy).as_matrix())
        assert np.allclose(rpy_to_matrix(matrix_to_rpy(rpy_to_matrix(rpy))), rpy_to_matrix(rpy))
        axis_angle = rng.normal(size=3)
        axis_angle *= rng.uniform(0, 3.1) / np.linalg.norm(axis_angle)
        assert np.allclose(rotation_log(rotation_exp(axis_angle)), axis_angle, atol=1e-8)


def test_cap_rotation_step_turns_at_most_the_cap_about_the_same_axis():
    now, target = np.array([math.pi, 0.0, 0.0]), np.array([math.pi, 0.0, 1.0])
    rpy, asked = cap_rotation_step(now, target, max_angle=0.1)
    assert asked == pytest.approx(1.0)
    turned = rotation_between(now, rpy)
    assert np.linalg.norm(turned) == pytest.approx(0.1)
    full = rotation_between(now, target)
    assert np.allclose(turned / 0.1, full / np.linalg.norm(full))
    small = np.array([math.pi, 0.0, 0.05])
    assert cap_rotation_step(now, small, max_angle=0.1)[0].tolist() == small.tolist()


def test_cap_joint_step_uses_lerobots_per_joint_clip():
    q_now = np.zeros(7)
    capped = cap_joint_step(q_now, np.array([0.5, -0.5, 0.05, 0, 0, 0, 0]), max_step=0.1)
    assert capped.tolist() == pytest.approx([0.1, -0.1, 0.05, 0, 0, 0, 0])


def test_watchdog_trips_once_per_stale_episode_with_a_fake_clock():
    clock = FakeClock()
    watchdog = StaleCommandWatchdog(0.5, clock)
    clock.now += 10.0
    assert not watchdog.poll()  # never fed: an idle robot is not stale
    watchdog.feed()
    clock.now += 0.4
    assert not watchdog.poll()
    clock.now += 0.2
    assert watchdog.poll()
    assert not watchdog.poll() and not watchdog.armed
    watchdog.feed()
    assert watchdog.armed
    with pytest.raises(ValueError, match="positive"):
        StaleCommandWatchdog(0.0, clock)
