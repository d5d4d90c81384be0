"""Privileged scripted expert for the pick scenes (conveyor, beam, pole push).

Paper: Appendix B (scenes and success criteria). The expert reads the true object state and its
future from the motion law (never available to evaluated policies). DESIGN.md's prototype notes
shaped it: a moving cup is grasped only if the hand moves *with* the cup while the fingers close.
So the fingers close only once the hand rides along with the cup, centred on it:

1. ``approach`` (fingers open, above the rim): go to a *meeting point* on the cup's path, the
   earliest one the hand can reach and settle at before the cup gets there, and wait there; as
   the cup comes within ``MERGE_S / 2`` of it, accelerate smoothly to the cup's speed so that hand
   and cup coincide when the merge ends (a relay hand-off: no step in velocity, which this arm
   follows badly). From then on track the cup (and go to it once it has stopped: a decelerating cup may
   come to rest short of the meeting point). Every target leads the cup by ``latency + 1/k_p``
   (``k_p`` the controller's position gain): an action takes effect ``latency`` later and a P
   controller lags a target moving at ``v`` by ``v / k_p``. A slow integral term removes the few mm
   of steady lag that remain (it depends on the arm's posture). A cup that is already past the
   hand is chased (the hand's 1 m/s cap is well above the cups' speeds).
2. ``descend``: lower the fingertips to the cup's upper half at a fixed speed (a step down swings
   this arm sideways). The yaw puts the fingers' closing axis across the motion (yaw = heading,
   the wrist's mid-range of the two headings), so once the wrist has turned, the open fingers
   (1.3 cm clearance each side of the cup) may wait low on the path and the cup slides in between
   them; before that, the hand goes down only right over the cup. Below the rim, a cup that gets
   within 2 mm of a finger sends the hand back up.
3. ``close``: once the hand is on the cup within a few mm (in the pads' width and across them),
   at grasp height and the wrist done turning, for several steps in a row, close while tracking.
   A grasp that ends far from the pads' centre (they are 2.1 cm wide) would let the cup creep out
   during the hold: re-open (fingers still around the cup) and re-centre.
4. ``lift``: once both fingers touch the cup, rise 20 cm at a moderate speed, keeping the cup's
   speed for a moment (the support drags the cup's bottom until it is clear), then brake to rest.

Targets are clamped to a reach box of the Panda (a cup still outside it is awaited at its edge).
Fingers that close on nothing, or a dropped cup, send the expert back to ``approach``.

A moving cup's plan is tried first (the expert itself, copied, driving a
:meth:`~DynamicSceneEnv.physics_copy` of the episode to its end). If the copied cup is not held, the meeting point
is planned again with each of PLAN_VARIANTS (the hand's planning speed and settling time: a more hurried hand
meets a fast cup earlier on its path, before it nears the belt's end) until one holds it in its copy; without
one, the first plan stands. A plan costs one such episode in a copy (0.13 s for a held cup at 20 cm/s), a
failing one up to six.
"""

from __future__ import annotations

import copy
import math
from enum import StrEnum

import numpy as np

from lerobot_ahead.envs.dynamic_scene_env import DynamicSceneEnv, PrivilegedState
from lerobot_ahead.envs.scenes.carried_cup import CUP_HALF_HEIGHT_M, CUP_RADIUS_M
from lerobot_ahead.sim.controller import ControllerGains, wrap_angle

HOVER_ABOVE_CUP_TOP_M = 0.025  # fingertips above the cup's rim while approaching
GRASP_ABOVE_CUP_CENTRE_M = 0.012  # fingertips there: the pads (2.4 cm tall) close on the upper half
EXTRA_LEAD_S = 0.008  # measured: the hand trails a steadily tracked cup by this much beyond 1 / k_p
# Meeting point: the hand's average reach speed (below the 1 m/s cap, for acceleration) and the
# time it needs to settle there; the merge (hand from rest to the cup's speed) lasts MERGE_S.
PLANNING_SPEED_M_S = 0.75
SETTLE_S = 0.2
# (planning speed [m/s], settling time [s]) tried in turn when the first plan does not hold the copied cup. Chosen on
# the conveyor accelerating from 40 cm/s, seeds 700000..700019 (not the benchmark's): of the 6 episodes the first
# plan lost, (0.75, 0) held 3, (1.0, 0.1) and (1.2, 0) 2 each, (0.9, 0.2) and (0.6, 0.2) 1 each.
PLAN_VARIANTS: tuple[tuple[float, float], ...] = ((0.75, 0.0), (1.0, 0.1), (1.2, 0.0), (0.9, 0.2), (0.6, 0.2))
MERGE_S = 0.3
CENTRING_GAIN_PER_S = 2.0  # integral gain on the hand-to-cup error; slow against the latency
CENTRING_RANGE_M = 0.01  # integrate only this near the cup (no wind-up while catching up) ...
CENTRING_MAX_M = 0.01  # ... and at most this much
FINGER_CLEARANCE_M = 0.008  # go below the rim only with the cup centred between the open fingers
STAY_LOW_M = 0.011  # below the rim, back up once the cup is this far off (a pad is 2 mm away)
OVER_CUP_M = 0.02  # before the wrist has turned, go down only this close over the cup
WRIST_TURNED_RAD = math.radians(10)  # the fingers straddle the path (they clear the cup to ~15 deg)
DESCENT_SPEED_M_S = 0.35
PRE_CLOSE = 0.2  # gripper command while centred low: 6.4 cm, 5 mm clearance, a short final close
PRE_CLOSE_C_M = 0.003
CLOSE_Z_M = 0.006  # close once the fingertips are this close to grasp height ...
CLOSE_XY_M = 0.005  # ... and the hand is on the cup within this ...
CLOSE_YAW_RAD = math.radians(4)  # ... with the wrist done turning (its overshoot shakes the arm) ...
CLOSE_AFTER_STEPS = 2  # ... for this many control steps in a row
GRASP_OFF_CENTRE_M = 0.006  # a grasp this far along the pads from their centre creeps out
GIVE_UP_CLOSE_S = 0.5  # after the close takes effect; the fingers need ~0.26 s to reach the cup
LIFT_M = 0.2
LIFT_SPEED_M_S = 0.3  # a gentle rise: the arm keeps up with the cup's speed while it lifts
LIFT_FOLLOW_S = 0.35  # keep the cup's speed this long after the lift starts ...
LIFT_STOP_S = 0.6  # ... then brake to rest over this long (an abrupt stop makes the cup slip)
REGRASP_DROP_S = 0.25  # a lifted cup out of the fingers this long counts as dropped
NOISE_FADE_M = 0.05  # DART noise fades to 0 over this height above the grasp (hover is 5.8 cm above it)
# Reach box of the Panda at grasp heights (base at the origin): radial distance and x range.
REACH_RADIUS_M = 0.76
# A cup at rest (a decelerating one that stopped) may be taken a little further out: the arm reaches 0.78 m
# at grasp heights within 0.3 mm, but hurried grasps out there fail (measured: with 0.78 for moving cups the
# conveyor at 40 cm/s, accelerating, fell to 38 of 60 from 81 of 100). Slow cups on a beam stop just past 0.76.
REACH_RADIUS_AT_REST_M = 0.78
REACH_X_M = (0.28, 0.8)
WRIST_NEUTRAL_YAW_RAD = math.pi / 4  # TCP yaw with joint 7 at mid-range, arm pointing along +x


class Phase(StrEnum):
    APPROACH = "approach"
    DESCEND = "descend"
    CLOSE = "close"
    LIFT = "lift"


def grasp_yaw(motion_direction: np.ndarray, bearing_rad: float = 0.0) -> float:
    """Yaw whose TCP x axis lies along the motion (fingers close across it), wrist mid-range.

    A parallel gripper is symmetric under a half turn, so both headings grasp the same way. Of the
    two, take the one that keeps the Panda's wrist roll (joint 7) far from its +-2.9 rad limits: with
    the arm pointing at bearing ``bearing_rad`` from the base, joint 7 sits near
    ``pi/4 + bearing - yaw`` (pi/4 at the ready pose, yaw 0). A wrist near its limit makes the
    differential IK realise yaw with joints 1 and 3 instead, and the arm drifts off its target.
    """
    heading = math.atan2(motion_direction[1], motion_direction[0])
    neutral = WRIST_NEUTRAL_YAW_RAD + bearing_rad
    candidates = [wrap_angle(heading), wrap_angle(heading + math.pi)]
    return min(candidates, key=lambda y: abs(wrap_angle(y - neutral)))


def clamp_to_reach(xy: np.ndarray, radius_m: float | None = None) -> np.ndarray:
    """The nearest point of the reach box (x range, radial distance from the base, REACH_RADIUS_M by default)."""
    radius = REACH_RADIUS_M if radius_m is None else radius_m
    x = float(np.clip(xy[0], *REACH_X_M))
    y_max = math.sqrt(max(radius**2 - x * x, 0.0))
    return np.array([x, float(np.clip(xy[1], -y_max, y_max))])


def merge(x: float, half_width: float) -> float:
    """C1 blend of 0 (x < -w) into x (x > w): the hand's offset from the meeting point when the
    cup's is ``x``. In between it is (x + w)^2 / 4w: constant acceleration from rest to the cup's
    speed, ending on the cup."""
    if x <= -half_width:
        return 0.0
    if x >= half_width:
        return x
    return (x + half_width) ** 2 / (4.0 * half_width)


class PickExpert:
    """State machine over the privileged state of a :class:`DynamicSceneEnv` (module docstring)."""

    def __init__(self, gains: ControllerGains | None = None) -> None:
        self.tracking_lag_s = 1.0 / (gains or ControllerGains()).position_gain + EXTRA_LEAD_S
        self.phase = Phase.APPROACH
        self.meeting_point: np.ndarray | None = None  # (2,) on the cup's path; None: track the cup
        self._merge_half_m = 0.0
        self._phase_start_s = 0.0
        self._yaw = 0.0
        self._bias = np.zeros(2)
        self._z_command = 0.0
        self._steps_on_cup = 0
        self._ungrasped_since: float | None = None
        self._lift_xy = np.zeros(2)
        self._lift_speed = 0.0
        self.planning_speed_m_s, self.settle_s = PLANNING_SPEED_M_S, SETTLE_S
        # Which PLAN_VARIANTS entry the plan uses (None: the first plan) and how many were tried in copies.
        self.plan_variant: int | None = None
        self.variants_tried = 0
        self._trying = False  # a copy of the expert playing a trial: it plans once and tries nothing

    # ------------------------------------------------------------------------------ planning
    def reset(self, env: DynamicSceneEnv) -> None:
        state = env.privileged_state()
        self._yaw = grasp_yaw(state.motion_direction)
        self._bias = np.zeros(2)
        self._set_phase(Phase.APPROACH, state.time_s)
        self.planning_speed_m_s, self.settle_s = PLANNING_SPEED_M_S, SETTLE_S
        self.plan_variant, self.variants_tried = None, 0
        self._plan_meeting(env, state)
        if self._trying or self.meeting_point is None or self.holds_in_copy(env):
            return
        for index, (speed, settle) in enumerate(PLAN_VARIANTS):
            self.planning_speed_m_s, self.settle_s = speed, settle
            self._plan_meeting(env, state)
            self.variants_tried += 1
            if self.meeting_point is not None and self.holds_in_copy(env):
                self.plan_variant = index
                return
        self.planning_speed_m_s, self.settle_s = PLANNING_SPEED_M_S, SETTLE_S
        self._plan_meeting(env, state)

    def holds_in_copy(self, env: DynamicSceneEnv) -> bool:
        """Whether this expert, as planned now, succeeds in a physics copy of ``env`` played to the episode's end."""
        twin, trial = env.physics_copy(), copy.deepcopy(self)
        trial._trying = True
        for _ in range(env.steps_left()):
            _, _, terminated, _, info = twin.step(trial.act(twin))
            if info["is_success"]:
                return True
            if terminated:
                return False
        return False

    def _set_phase(self, phase: Phase, now: float) -> None:
        self.phase, self._phase_start_s = phase, now
        self._steps_on_cup = 0
        self._ungrasped_since = None

    def _plan_meeting(self, env: DynamicSceneEnv, state: PrivilegedState) -> None:
        """The earliest point p(T) of the cup's path that the hand reaches and settles at before the
        cup comes within MERGE_S / 2 of it (module docstring, step 1). None for a still cup."""
        self.meeting_point = None
        speed = self._cup_speed(env, state.time_s)
        if speed < 1e-3:
            return
        hover = env.predict_object_position(state.time_s)[2] + CUP_HALF_HEIGHT_M + HOVER_ABOVE_CUP_TOP_M
        for dt in np.arange(0.0, 6.0, env.control_dt):
            point = self._ahead(env, state.object_position, state.time_s, dt)
            if np.linalg.norm(clamp_to_reach(point[:2]) - point[:2]) > 1e-6:
                continue  # out of reach
            reach = np.linalg.norm(np.array([*point[:2], hover]) - state.tcp_position)
            if dt - MERGE_S / 2 >= state.latency_s + reach / self.planning_speed_m_s + self.settle_s:
                self.meeting_point = point[:2]
                self._merge_half_m = 0.5 * MERGE_S * self._cup_speed(env, state.time_s + dt)
                return

    @staticmethod
    def _ahead(env: DynamicSceneEnv, cup: np.ndarray, now: float, dt: float) -> np.ndarray:
        """The cup's true position plus the motion law's displacement over ``dt`` (robust to a push)."""
        return cup + env.predict_object_position(now + dt) - env.predict_object_position(now)

    @staticmethod
    def _cup_speed(env: DynamicSceneEnv, t: float) -> float:
        dt = env.control_dt
        return float(np.linalg.norm(env.predict_object_position(t + dt)[:2] - env.predict_object_position(t)[:2])) / dt

    @staticmethod
    def _direction(state: PrivilegedState) -> np.ndarray:
        return state.motion_direction[:2] / max(float(np.linalg.norm(state.motion_direction[:2])), 1e-9)

    def _tracking_target(self, env: DynamicSceneEnv, state: PrivilegedState) -> np.ndarray:
        """Hand target in xy: the cup ``latency + lag`` ahead, merged from the meeting point."""
        now, cup = state.time_s, state.object_position
        at_rest = self._cup_speed(env, now) < 1e-3
        if self.meeting_point is not None and at_rest:
            self.meeting_point = None  # a decelerating cup that stopped short of the meeting point: go to it
        lead_point = self._ahead(env, cup, now, state.latency_s + self.tracking_lag_s)[:2]
        point = lead_point
        if self.meeting_point is not None:
            direction = self._direction(state)
            x_lead = float(np.dot(lead_point - self.meeting_point, direction))
            # Back from the cup's lead point to where the merge puts the hand, along the path.
            point = lead_point + direction * (merge(x_lead, self._merge_half_m) - x_lead)
        error = cup[:2] - state.tcp_position[:2]
        if float(np.linalg.norm(error)) < CENTRING_RANGE_M and self.phase is not Phase.LIFT:
            self._bias = np.clip(
                self._bias + CENTRING_GAIN_PER_S * error * env.control_dt, -CENTRING_MAX_M, CENTRING_MAX_M
            )
        return clamp_to_reach(point + self._bias, REACH_RADIUS_AT_REST_M if at_rest else None)

    # ------------------------------------------------------------------------------- acting
    def act(self, env: DynamicSceneEnv) -> np.ndarray:
        state = env.privileged_state()
        now = state.time_s
        cup = state.object_position
        target_xy = self._tracking_target(env, state)
        resting_z = env.predict_object_position(now)[2]  # the cup's centre height on its support
        grasp_z = resting_z + GRASP_ABOVE_CUP_CENTRE_M
        rim_z = resting_z + CUP_HALF_HEIGHT_M
        hover_z = rim_z + HOVER_ABOVE_CUP_TOP_M
        # Hand-to-cup error in the hand's axes: c along the fingers' closing direction (the open pads
        # clear the cup by 13 mm each side), p along the pads' width; and the hand's distance from
        # the cup's path.
        error = cup[:2] - state.tcp_position[:2]
        p_axis = np.array([math.cos(state.tcp_yaw), math.sin(state.tcp_yaw)])
        on_p = float(abs(np.dot(error, p_axis)))
        on_c = float(abs(p_axis[0] * error[1] - p_axis[1] * error[0]))
        direction = self._direction(state)
        off_path = float(abs(direction[0] * error[1] - direction[1] * error[0]))
        wrist_turned = abs(wrap_angle(state.tcp_yaw - self._yaw)) < WRIST_TURNED_RAD
        # Where the open fingers may be below the rim: straddling the path once the wrist has turned
        # (the cup slides in between them), else right over the cup.
        may_go_low = (
            off_path < FINGER_CLEARANCE_M if wrist_turned else (on_c < FINGER_CLEARANCE_M and on_p < OVER_CUP_M)
        )
        grasped = env.success_tracker.grasped(env.data)

        if self.phase is Phase.APPROACH:
            self._z_command = hover_z
            if off_path < FINGER_CLEARANCE_M:
                self._set_phase(Phase.DESCEND, now)
            return self._command(target_xy, hover_z, gripper=0.0)

        if self.phase is Phase.DESCEND:
            below_rim = state.tcp_position[2] < rim_z + 0.005
            near_finger = (off_path if wrist_turned else on_c) > STAY_LOW_M and on_p < CUP_RADIUS_M + 0.011
            if (below_rim and near_finger) or off_path > STAY_LOW_M:  # a pad would touch the cup
                self._set_phase(Phase.APPROACH, now)
                return self._command(target_xy, hover_z, gripper=0.0)
            # Down at DESCENT_SPEED (a step down swings this arm sideways); below the rim only where
            # the open fingers clear the cup.
            floor_z = grasp_z if may_go_low else rim_z + 0.005
            self._z_command = max(self._z_command - DESCENT_SPEED_M_S * env.control_dt, floor_z)
            if not may_go_low:
                self._z_command = max(self._z_command, floor_z)
            on_cup = abs(state.tcp_position[2] - grasp_z) < CLOSE_Z_M and max(on_c, on_p) < CLOSE_XY_M
            wrist_settled = abs(wrap_angle(state.tcp_yaw - self._yaw)) < CLOSE_YAW_RAD
            self._steps_on_cup = self._steps_on_cup + 1 if (on_cup and wrist_settled) else 0
            if self._steps_on_cup >= CLOSE_AFTER_STEPS:  # the hand has been riding with the cup
                self._set_phase(Phase.CLOSE, now)
                return self._command(target_xy, grasp_z, gripper=1.0)
            between_pads = below_rim and on_c < PRE_CLOSE_C_M and on_p < 0.01
            return self._command(target_xy, self._z_command, gripper=PRE_CLOSE if between_pads else 0.0)

        if self.phase is Phase.CLOSE:
            closed_on_it = state.gripper_width_m < 2 * CUP_RADIUS_M + 0.002
            if grasped and closed_on_it and on_p > GRASP_OFF_CENTRE_M:
                self._set_phase(Phase.DESCEND, now)  # it would creep out of the pads: re-centre
                self._z_command = grasp_z
                return self._command(target_xy, grasp_z, gripper=PRE_CLOSE)
            if grasped and closed_on_it:
                self._start_lift(env, state, target_xy)
            elif now - self._phase_start_s > state.latency_s + GIVE_UP_CLOSE_S:
                self._set_phase(Phase.APPROACH, now)  # missed: re-open above the cup, try again
                self.meeting_point = None
                return self._command(target_xy, hover_z, gripper=0.0)
            else:
                return self._command(target_xy, grasp_z, gripper=1.0)

        # LIFT. A dropped cup sends the expert back to the approach.
        if grasped:
            self._ungrasped_since = None
        elif self._ungrasped_since is None:
            self._ungrasped_since = now
        elif now - self._ungrasped_since > REGRASP_DROP_S:
            self._set_phase(Phase.APPROACH, now)
            self.meeting_point = None
            return self._command(target_xy, hover_z, gripper=0.0)
        tau = now - self._phase_start_s + state.latency_s + self.tracking_lag_s
        xy = clamp_to_reach(self._lift_xy + self._path_length(tau) * self._direction(state))
        z = grasp_z + min(LIFT_SPEED_M_S * (now - self._phase_start_s), LIFT_M)
        return self._command(xy, z, gripper=1.0)

    def execution_noise_scale(self, env: DynamicSceneEnv) -> float:
        """Share of a recording's DART noise to execute now (``lerobot_ahead.scripts.execution_noise``):
        1 from NOISE_FADE_M above grasp height up, fading linearly to 0 at grasp height, 0 while
        closing and lifting. The demonstrations then show recoveries from a hand that is off the cup,
        high or low, and the final few millimetres (CLOSE_XY_M) are still reached."""
        if self.phase in (Phase.CLOSE, Phase.LIFT):
            return 0.0
        state = env.privileged_state()
        grasp_z = env.predict_object_position(state.time_s)[2] + GRASP_ABOVE_CUP_CENTRE_M
        return float(np.clip((state.tcp_position[2] - grasp_z) / NOISE_FADE_M, 0.0, 1.0))

    def follow(self, env: DynamicSceneEnv) -> None:
        """Keep the phase in step with a hand that another driver moves (DAgger labelling,
        ``lerobot-ahead-sim-record --label_with_expert=true``): a cup that hand has grasped is lifted from
        where it is, not lowered back and let go, which is what the approach or descent would command."""
        if self.phase in (Phase.CLOSE, Phase.LIFT) or not env.success_tracker.grasped(env.data):
            return
        state = env.privileged_state()
        self._start_lift(env, state, state.object_position[:2].copy())
        grasp_z = env.predict_object_position(state.time_s)[2] + GRASP_ABOVE_CUP_CENTRE_M
        risen = float(np.clip(state.tcp_position[2] - grasp_z, 0.0, LIFT_M))
        self._phase_start_s -= risen / LIFT_SPEED_M_S  # the lift's height ramp continues from the hand's height

    def _start_lift(self, env: DynamicSceneEnv, state: PrivilegedState, target_xy: np.ndarray) -> None:
        self._set_phase(Phase.LIFT, state.time_s)
        self._lift_speed = self._cup_speed(env, state.time_s)
        lead = state.latency_s + self.tracking_lag_s
        self._lift_xy = target_xy - self._path_length(lead) * self._direction(state)  # where tau = 0

    def _path_length(self, tau: float) -> float:
        """Distance along the motion covered ``tau`` after the lift started: the cup's speed for
        LIFT_FOLLOW_S, then a constant deceleration to rest over LIFT_STOP_S."""
        v, follow, stop = self._lift_speed, LIFT_FOLLOW_S, LIFT_STOP_S
        if tau <= follow:
            return v * tau
        braking = min(tau - follow, stop)
        return v * follow + v * braking - v * braking * braking / (2 * stop)

    def _command(self, xy: np.ndarray, z: float, gripper: float) -> np.ndarray:
        return np.array([xy[0], xy[1], z, self._yaw, gripper], dtype=np.float32)
