"""Privileged scripted expert for the rolling ball: put the closed fingers in the ball's path.

Paper: Appendix B "Rolling ball" (the gripper must stop the ball). The expert reads the ball's
future from the motion law, picks the earliest point of the path that the hand can reach (with
the latency and a settling margin) before the ball gets there, hovers above it, lowers the fingers
to the board with the closing axis across the path and the gripper half closed (a 4 cm gap, less
than the ball's 6.4 cm), and waits for the ball.
"""

from __future__ import annotations

import numpy as np

from lerobot_ahead.envs.dynamic_scene_env import DynamicSceneEnv
from lerobot_ahead.envs.scenes.rolling_ball import BALL_RADIUS_M
from lerobot_ahead.experts.pick_expert import grasp_yaw

FINGERTIPS_ABOVE_BOARD_M = 0.012
HOVER_ABOVE_BOARD_M = 0.12
HALF_CLOSED = 0.5  # gripper command: 4 cm between the fingers
PLANNING_SPEED_M_S = 0.7  # average speed of a reach, below the 1 m/s cap for acceleration
SETTLE_MARGIN_S = 0.45
HORIZON_S = 5.0
REACHABLE_Y_M = 0.42


class BallBlockExpert:
    """Chooses a blocking point once per episode, then holds the fingers there."""

    def __init__(self) -> None:
        self.block_point: np.ndarray | None = None
        self._yaw = 0.0

    def reset(self, env: DynamicSceneEnv) -> None:
        state = env.privileged_state()
        self._yaw = grasp_yaw(state.motion_direction, state.tcp_yaw)
        self.block_point = self._plan(env)

    def _plan(self, env: DynamicSceneEnv) -> np.ndarray:
        state = env.privileged_state()
        times = state.time_s + np.arange(0.0, HORIZON_S, 1.0 / 60.0)
        fallback = None
        for t in times:
            ball = env.predict_object_position(float(t))
            if abs(ball[1]) > REACHABLE_Y_M or not 0.25 < ball[0] < 0.8:
                continue
            travel = float(np.linalg.norm(ball[:2] - state.tcp_position[:2])) + abs(state.tcp_position[2] - ball[2])
            needed = state.latency_s + travel / PLANNING_SPEED_M_S + SETTLE_MARGIN_S
            fallback = ball if fallback is None else fallback
            if t - state.time_s >= needed:
                return ball
        return fallback if fallback is not None else env.predict_object_position(state.time_s)

    def act(self, env: DynamicSceneEnv) -> np.ndarray:
        assert self.block_point is not None, "call reset(env) first"
        state = env.privileged_state()
        board_z = self.block_point[2] - BALL_RADIUS_M
        xy_error = float(np.linalg.norm(state.tcp_position[:2] - self.block_point[:2]))
        z = board_z + (FINGERTIPS_ABOVE_BOARD_M if xy_error < 0.03 else HOVER_ABOVE_BOARD_M)
        return np.array([self.block_point[0], self.block_point[1], z, self._yaw, HALF_CLOSED], dtype=np.float32)
