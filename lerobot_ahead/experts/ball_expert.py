"""Privileged scripted expert for the rolling ball: put the fingers in the ball's path.

Paper: Appendix B "Rolling ball" (the gripper must stop the ball: its speed drops after the first
contact). The expert reads the ball's future from the motion law.

* Rolling ball: pick the *blocking point*, the earliest point of the path (within reach, before the
  board's end) that the hand reaches in time, with the fingers' closing axis across the path and
  the gripper half closed (a 4 cm gap: the 6.4 cm ball meets both fingers, and the 20 cm wide palm
  above them). The reach time is modelled from this arm's measured point-to-point times
  (``latency + REACH_OVERHEAD_S + d * REACH_S_PER_M`` for a distance ``d``); the hand need not be
  settled, only there: the ball hitting a slow hand loses most of its speed. If no point can be
  reached in time (a ball accelerating down a steep incline crosses the 1.2 m board in about a
  second), take the point with the least lateness. Then go straight there, fingertips just above
  the board, and wait for the ball.
* Resting ball (speed 0, the static variant of the success check: after first contact the ball
  must stay below 5 cm/s for 0.5 s): centre the open hand over the ball, lower the open fingers
  (8 cm) around it (6.4 cm) and, slowly at the end, the palm onto its top. A touch from the side
  would kick the ball at about twice the hand's speed (the arm never stands perfectly still); a
  touch from above pins it on the board, where it can at most roll at half the hand's drift.
"""

from __future__ import annotations

import math

import numpy as np

from lerobot_ahead.envs.dynamic_scene_env import DynamicSceneEnv, PrivilegedState
from lerobot_ahead.envs.scenes.rolling_ball import BALL_RADIUS_M, BOARD_HALF_LENGTH_M
from lerobot_ahead.experts.pick_expert import clamp_to_reach, grasp_yaw

FINGERTIPS_ABOVE_BOARD_M = 0.012
HALF_CLOSED = 0.5  # gripper command: 4 cm between the fingers
# Reach-time model of this arm (1 m/s cap, 5 m/s^2 up, braking at half that, P tail), measured:
# 0.39 m in 0.77 s, 0.56 m in 1.07 s to within 2 cm, latency included.
REACH_OVERHEAD_S = 0.1
REACH_S_PER_M = 1.4
SAFETY_S = 0.1  # extra slack wanted at the blocking point
HORIZON_S = 6.0
BOARD_END_MARGIN_M = 0.06
# Resting ball: the open fingers (8 cm) straddle it (6.4 cm) and the palm comes down on its top.
HOVER_ABOVE_BALL_TOP_M = 0.02  # fingertips above the ball's top while centring
CENTRED_M = 0.003
LOWER_SPEED_M_S = 0.1
TOUCH_SPEED_M_S = 0.02  # the last SLOW_LAST_M before the palm touches
SLOW_LAST_M = 0.015
PALM_ABOVE_FINGERTIPS_M = 0.0434  # Franka Hand: palm face to the TCP between the fingertips
PALM_PRESS_M = 0.006  # commanded; the arm stops a few mm above a low target
NOISE_FADE_M = 0.05  # DART noise fades to 0 over 5 cm of the descent


class BallBlockExpert:
    """Chooses a blocking point once per episode, then holds the fingers there (module docstring)."""

    def __init__(self) -> None:
        self.block_point: np.ndarray | None = None
        # Slack of the chosen blocking point by the reach-time model [s]: negative when no point of
        # the path can be reached before the ball (the plan is then the least late one).
        self.plan_slack_s = math.inf
        self._yaw = 0.0
        self._static = False
        self._z_command = 0.0

    def reset(self, env: DynamicSceneEnv) -> None:
        state = env.privileged_state()
        self._yaw = grasp_yaw(state.motion_direction)
        speed = float(np.linalg.norm(env.predict_object_position(state.time_s + 0.1) - state.object_position)) / 0.1
        self._static = speed < 1e-3
        self.plan_slack_s = math.inf
        self._z_command = float(state.object_position[2]) + BALL_RADIUS_M + HOVER_ABOVE_BALL_TOP_M
        self.block_point = state.object_position.copy() if self._static else self._plan(env, state)

    @staticmethod
    def _board_z(ball: np.ndarray) -> float:
        """Height of the board under the ball's centre (the incline is at most 15 degrees)."""
        return float(ball[2] - BALL_RADIUS_M)

    def _plan(self, env: DynamicSceneEnv, state: PrivilegedState) -> np.ndarray:
        """The earliest reachable blocking point with SAFETY_S of slack, else the least late one."""
        scene = env.scene
        board_end = BOARD_HALF_LENGTH_M * math.cos(scene.episode.slope_rad) - BOARD_END_MARGIN_M
        best, best_slack = None, -np.inf
        for dt in np.arange(0.0, HORIZON_S, 1.0 / 60.0):
            ball = env.predict_object_position(state.time_s + dt)
            along = float(np.dot(ball - scene.board_point(0.0), scene.motion_direction()))
            if along > board_end:
                break  # past the board's end
            if np.linalg.norm(clamp_to_reach(ball[:2]) - ball[:2]) > 1e-6:
                continue  # out of reach
            hand_goal = np.array([ball[0], ball[1], self._board_z(ball) + FINGERTIPS_ABOVE_BOARD_M])
            distance = float(np.linalg.norm(hand_goal - state.tcp_position))
            slack = dt - (state.latency_s + REACH_OVERHEAD_S + REACH_S_PER_M * distance)
            if slack >= SAFETY_S:
                self.plan_slack_s = slack
                return ball
            if slack > best_slack:
                best, best_slack = ball, slack
        self.plan_slack_s = best_slack
        return best if best is not None else state.object_position.copy()

    def act(self, env: DynamicSceneEnv) -> np.ndarray:
        assert self.block_point is not None, "call reset(env) first"
        state = env.privileged_state()
        if self._static:
            return self._act_static(env, state)
        z = self._board_z(self.block_point) + FINGERTIPS_ABOVE_BOARD_M
        return self._command(self.block_point[:2], z, HALF_CLOSED)

    def _act_static(self, env: DynamicSceneEnv, state: PrivilegedState) -> np.ndarray:
        """Open hand centred over the ball, lowered until the palm rests on the ball's top."""
        ball = state.object_position
        ball_top = ball[2] + BALL_RADIUS_M
        press_z = ball_top - PALM_ABOVE_FINGERTIPS_M - PALM_PRESS_M  # TCP height, palm on the ball
        centred = float(np.linalg.norm(state.tcp_position[:2] - ball[:2])) < CENTRED_M
        if centred or self._z_command < ball_top:  # once the fingers are around it, keep going
            near = self._z_command < press_z + SLOW_LAST_M
            rate = TOUCH_SPEED_M_S if near else LOWER_SPEED_M_S
            self._z_command = max(self._z_command - rate * env.control_dt, press_z)
        return self._command(ball[:2], self._z_command, 0.0)

    def follow(self, env: DynamicSceneEnv) -> None:
        """Nothing to keep in step with a hand another driver moves (DAgger labelling): every command
        is computed from the true state of the ball (static) or from the fixed block point (rolling)."""

    def execution_noise_scale(self, env: DynamicSceneEnv) -> float:
        """Share of a recording's DART noise to execute now: fading linearly to 0 over the last
        NOISE_FADE_M above the hover height over a resting ball (measured, seeds 500000..500011: with 1
        cm of noise down to the ball 0 of 12 static episodes succeeded, 5 of 12 without noise, both under
        the old static check), above the
        block height for a rolling one, so the hand still ends where the expert puts it."""
        state = env.privileged_state()
        if self._static:
            floor = state.object_position[2] + BALL_RADIUS_M + HOVER_ABOVE_BALL_TOP_M
        else:
            assert self.block_point is not None, "call reset(env) first"
            floor = self._board_z(self.block_point) + FINGERTIPS_ABOVE_BOARD_M
        return float(np.clip((state.tcp_position[2] - floor) / NOISE_FADE_M, 0.0, 1.0))

    def _command(self, xy: np.ndarray, z: float, gripper: float) -> np.ndarray:
        return np.array([xy[0], xy[1], z, self._yaw, gripper], dtype=np.float32)
