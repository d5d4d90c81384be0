"""Privileged scripted expert for the pick scenes (conveyor, beam, pole push).

Paper: Appendix B (scenes and success criteria). The expert reads the true object state and its
future from the motion law (never available to evaluated policies) and plans an intercept within the
arm's limits. DESIGN.md's prototype notes shaped it: a moving cup is grasped only if the hand moves
with the cup while the fingers close, or waits at the intercept point. This expert does both:

1. ``intercept``: pick the earliest time T at which the hand, starting now and with the latency,
   can be waiting at the cup's predicted position p(T), with margin before the cup leaves the
   workspace; go above p(T), then down to grasp height with the fingers open across the path, so the
   cup slides between them.
2. ``close``: once the cup, at the time a command takes effect (now + latency), is about to reach
   the hand, track it (targets are its position at now + latency + the controller's lag) and close.
3. ``lift``: once both fingers hold the cup, rise 20 cm a little downstream, and hold.

A grasp that does not hold re-opens and plans a new intercept.
"""

from __future__ import annotations

import math
from enum import StrEnum

import numpy as np

from lerobot_ahead.envs.dynamic_scene_env import DynamicSceneEnv, PrivilegedState
from lerobot_ahead.envs.scenes.carried_cup import CUP_HALF_HEIGHT_M, WORKSPACE_HALF_LENGTH_M
from lerobot_ahead.sim.controller import ControllerGains, wrap_angle

HOVER_ABOVE_CUP_TOP_M = 0.06
GRASP_ABOVE_CUP_CENTRE_M = 0.012  # the pads close on the cup's upper half
LIFT_M = 0.2
LIFT_FOLLOW_S = 0.3
PLANNING_SPEED_M_S = 0.6  # average reach speed, below the 1 m/s cap to leave room for acceleration
SETTLE_S = 0.35  # hover, descend and settle at the intercept point
CLOSE_AND_LIFT_S = 0.6  # time the cup travels while the fingers close and the hand lifts
CLOSE_LEAD_S = 0.12  # start tracking and closing this long before the cup reaches the fingers
GIVE_UP_CLOSE_S = 0.6
REACH_X_M = (0.3, 0.75)
REACH_Y_M = 0.45


class Phase(StrEnum):
    INTERCEPT = "intercept"
    CLOSE = "close"
    LIFT = "lift"


def grasp_yaw(motion_direction: np.ndarray, current_yaw: float) -> float:
    """Yaw whose TCP x axis lies along the motion (fingers close across it), nearest the current yaw.

    A parallel gripper is symmetric under a half turn, so both headings grasp the same way.
    """
    heading = math.atan2(motion_direction[1], motion_direction[0])
    candidates = [wrap_angle(heading), wrap_angle(heading + math.pi)]
    return min(candidates, key=lambda y: abs(wrap_angle(y - current_yaw)))


class PickExpert:
    """State machine over the privileged state of a :class:`DynamicSceneEnv` (module docstring)."""

    def __init__(self, gains: ControllerGains | None = None) -> None:
        self.tracking_lag_s = 1.0 / (gains or ControllerGains()).position_gain
        self.phase = Phase.INTERCEPT
        self.intercept_point = np.zeros(3)
        self._phase_start_s = 0.0
        self._yaw = 0.0
        self._lift_xy = np.zeros(2)
        self._lowered = False

    def reset(self, env: DynamicSceneEnv) -> None:
        state = env.privileged_state()
        self._yaw = grasp_yaw(state.motion_direction, state.tcp_yaw)
        self._plan(env, state)

    def _plan(self, env: DynamicSceneEnv, state: PrivilegedState) -> None:
        """Choose the intercept point p(T) for the earliest feasible T (module docstring, step 1)."""
        self.phase, self._phase_start_s = Phase.INTERCEPT, state.time_s
        self._lowered = False
        offset = state.object_position - env.predict_object_position(state.time_s)  # after any bump
        chosen = None
        for dt in np.arange(0.0, 8.0, 1.0 / 30.0):
            point = env.predict_object_position(state.time_s + dt) + offset
            if not (REACH_X_M[0] < point[0] < REACH_X_M[1] and abs(point[1]) < REACH_Y_M):
                continue
            downstream = env.predict_object_position(state.time_s + dt + CLOSE_AND_LIFT_S) + offset
            if not self._inside_workspace(env, downstream):
                break
            distance = float(np.linalg.norm(point - state.tcp_position))
            chosen = point
            if dt >= state.latency_s + distance / PLANNING_SPEED_M_S + SETTLE_S:
                break
        self.intercept_point = state.object_position.copy() if chosen is None else chosen

    @staticmethod
    def _inside_workspace(env: DynamicSceneEnv, point: np.ndarray) -> bool:
        scene = env.scene
        along = float(np.dot(point - scene.episode.track_position, scene.track_axis()))
        return abs(along) < WORKSPACE_HALF_LENGTH_M - 0.05

    def act(self, env: DynamicSceneEnv) -> np.ndarray:
        state = env.privileged_state()
        now = state.time_s
        lead = state.latency_s + self.tracking_lag_s
        # The cup's true position now plus the motion law's displacement (robust to a bump).
        offset = state.object_position - env.predict_object_position(now)
        resting_z = env.predict_object_position(now)[2]  # the cup's centre height on its support
        grasp_z = resting_z + GRASP_ABOVE_CUP_CENTRE_M
        grasped = env.success_tracker.grasped(env.data)

        if self.phase is Phase.INTERCEPT:
            hover_z = resting_z + CUP_HALF_HEIGHT_M + HOVER_ABOVE_CUP_TOP_M
            xy_error = float(np.linalg.norm(state.tcp_position[:2] - self.intercept_point[:2]))
            self._lowered = xy_error < (0.03 if self._lowered else 0.012)  # hysteresis: no bobbing
            z = grasp_z if self._lowered else hover_z
            cup_soon = env.predict_object_position(now + state.latency_s + CLOSE_LEAD_S) + offset
            to_hand = float(np.dot(state.tcp_position - cup_soon, state.motion_direction))
            if to_hand <= 0.005 and state.tcp_position[2] - grasp_z < 0.01:
                self.phase, self._phase_start_s = Phase.CLOSE, now
            elif to_hand < -0.03 and not grasped:  # the cup got past the hand: plan again
                self._plan(env, state)
            return self._command(self.intercept_point[:2], z, gripper=0.0)
        if self.phase is Phase.CLOSE:
            cup_at_effect = env.predict_object_position(now + lead) + offset
            if grasped and now - self._phase_start_s > state.latency_s:
                self.phase, self._phase_start_s = Phase.LIFT, now
                follow = env.predict_object_position(now + lead + LIFT_FOLLOW_S) - env.predict_object_position(now)
                self._lift_xy = state.object_position[:2] + follow[:2]
            elif now - self._phase_start_s > GIVE_UP_CLOSE_S + state.latency_s:
                self._plan(env, state)  # missed: re-open and intercept again
                return self._command(self.intercept_point[:2], grasp_z + 0.1, gripper=0.0)
            return self._command(cup_at_effect[:2], grasp_z, gripper=1.0)
        # LIFT: rise toward a point a little downstream (the support drags the cup's bottom until it
        # is clear), then hold. A dropped cup sends the expert back to planning.
        if not grasped and now - self._phase_start_s > 1.0 + state.latency_s:
            self._plan(env, state)
        return self._command(self._lift_xy, grasp_z + LIFT_M, gripper=1.0)

    def _command(self, xy: np.ndarray, z: float, gripper: float) -> np.ndarray:
        return np.array([xy[0], xy[1], z, self._yaw, gripper], dtype=np.float32)
