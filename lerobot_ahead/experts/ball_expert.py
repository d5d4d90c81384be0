"""Privileged scripted expert for the rolling ball: put the fingers in the ball's path.

Paper: Appendix B "Rolling ball" (the gripper must stop the ball: its speed drops after the first
contact). The expert reads the ball's future from the motion law.

* Rolling ball: pick the *blocking point*, the earliest point of the path (within reach, before the
  board's end) that the hand reaches in time, with the fingers' closing axis across the path and
  the gripper half closed (a 4 cm gap: the 6.4 cm ball meets both fingers, and the 20 cm wide palm
  above them). The reach is simulated, not modelled: a copy of the env's controller reference
  (deterministic, robot-only; the arm tracks it within 7 mm) is stepped toward each candidate exactly
  as the env steps it, latency included (the old linear model, 0.1 s + 1.4 s/m plus 0.1 s of slack,
  was about 0.1 s pessimistic on this arm's measured moves). The hand need not be settled, only
  there: within THERE_XY_M of the point and at most THERE_Z_M above it, low enough that the ball
  (its centre 3.2 cm above the board) runs into the fingers. A straight-line bang-bang bound screens
  the candidates first, so an episode's plan costs 0.1 s on average (at most about 0.6 s). If no
  point can be reached in time (a ball accelerating down a steep incline crosses the 1.2 m board in
  about a second), take the least late one. Then go straight there, fingertips just above the
  board, and wait for the ball.
* The plan is then tried in a :meth:`~DynamicSceneEnv.physics_copy` of the episode (its whole physics,
  ball included; about 20 ms). If the copied ball is not stopped (mostly after a late plan, rarely after
  an on-time one), the expert searches: up to
  SEARCH_ROLLOUTS random two-phase schedules (:class:`InterceptSchedule`: an aim point on the line
  through a blocking point, to keep the hand at speed, then the blocking point itself, off the path by
  up to 4 cm across and -5 to +15 cm along it, fingertips 1.5-5 cm above the board, the gripper open or
  half closed), each played in its own copy, the first that stops the copied ball taken. Without one, a
  second stage: the cross-entropy method over :class:`KnotSchedule` s (six TCP targets 0.2 s apart,
  linearly interpolated, the gripper open), 16 rounds of 64, each scored by how close the hand comes to
  the ball in its copy, the first that stops the ball taken. Without one either, the plan stands. A plan
  and its search are done once, at reset (about 50 s at most).
* Resting ball (speed 0, the static variant of the success check: after first contact the ball
  must stay below 5 cm/s for 0.5 s): centre the open hand over the ball, lower the open fingers
  (8 cm) around it (6.4 cm) and, slowly at the end, the palm onto its top. A touch from the side
  would kick the ball at about twice the hand's speed (the arm never stands perfectly still); a
  touch from above pins it on the board, where it can at most roll at half the hand's drift.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import mujoco
import numpy as np

from lerobot_ahead.envs.dynamic_scene_env import DynamicSceneEnv, PrivilegedState
from lerobot_ahead.envs.scenes.rolling_ball import BALL_RADIUS_M, BOARD_HALF_LENGTH_M
from lerobot_ahead.experts.pick_expert import clamp_to_reach, grasp_yaw
from lerobot_ahead.sim.latency import control_segments
from lerobot_ahead.sim.panda import FINGER_BODIES, HAND_BODY

# Fingertips above the board at the blocking point: below the ball's centre (3.2 cm), so it runs into
# the fingers (measured, 40 episodes accelerating at 30 / 20 cm/s: 1.2 cm 33 / 35, 2 cm 34 / 37,
# 2.5 cm 34 / 38, 3 cm 34 / 37, 3.5 cm 33 / 37 stopped; the higher the less the hand has to descend).
FINGERTIPS_ABOVE_BOARD_M = 0.025
HALF_CLOSED = 0.5  # gripper command: 4 cm between the fingers
# Slack wanted at the blocking point: none, the reach is simulated. The earliest point in time is best: a
# later one meets a faster ball, an earlier late one a hand still on its way (measured, 100 episodes
# accelerating at 15 / 20 / 25 / 30 cm/s: 0 s 98 / 96 / 92 / 84 stopped, +0.034 s 96 / 91 / 89 / 83,
# -0.034 s 97 / 95 / 90 / 83).
SAFETY_S = 0.0
PLAN_STEP_S = 1.0 / 30.0  # candidate blocking points: the ball's path at control-step times
# The hand blocks once its TCP is within THERE_XY_M of the point horizontally and at most THERE_Z_M above
# it (measured, 40 episodes accelerating at 30 cm/s, fingertips at 1.2 cm: 2 / 2, 3 / 3, 5 / 3 and
# 3 / 4.5 cm all 33 stopped).
THERE_XY_M = 0.03
THERE_Z_M = 0.03
LATE_LOOKAHEAD_S = 0.5  # how late a plan is simulated to be, at most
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
# The search: how many schedules at most (each a physics copy played for up to
# SEARCH_HORIZON_S, about 20 ms), drawn from a fixed seed, so an episode's plan is reproducible.
SEARCH_ROLLOUTS = 500
SEARCH_HORIZON_S = 2.0
SEARCH_SEED = 0
SEARCH_EARLIEST_S = 0.2  # blocking points at least this far ahead (the hand is still for the latency)
SEARCH_ACROSS_M = 0.04
SEARCH_ALONG_M = (-0.05, 0.15)
SEARCH_FINGERTIPS_ABOVE_BOARD_M = (0.015, 0.05)
SEARCH_AIM_BEYOND_M = 0.4
SEARCH_FIRST_SWITCH_S = 0.15
# Its second stage, the cross-entropy method over knot schedules: KNOTS TCP targets KNOT_SPACING_S apart
# (the gripper open), REFINE_POPULATION a round, the best REFINE_ELITE kept, REFINE_ROUNDS rounds, every
# knot coordinate first spread by REFINE_SPREAD_M around the plan's blocking point, never below REFINE_SPREAD_FLOOR_M.
KNOTS = 6
KNOT_SPACING_S = 0.2
REFINE_POPULATION = 64
REFINE_ELITE = 8
REFINE_ROUNDS = 16
REFINE_SPREAD_M = 0.15
REFINE_SPREAD_FLOOR_M = 0.01


def min_reach_time_s(distance_m: float, speed_max_m_s: float, accel_max_m_s2: float) -> float:
    """Straight-line bang-bang time over ``distance_m`` under the end-effector caps (a lower bound)."""
    if distance_m <= speed_max_m_s**2 / accel_max_m_s2:
        return 2.0 * math.sqrt(distance_m / accel_max_m_s2)
    return distance_m / speed_max_m_s + speed_max_m_s / accel_max_m_s2


def simulate_hand(env: DynamicSceneEnv, goal: np.ndarray, yaw: float, duration_s: float) -> np.ndarray:
    """Reference TCP positions (n, 3) at the end of each of the next control steps when ``goal`` and
    ``yaw`` are commanded from now on: copies of the env's controller and latency queue, stepped through
    the same :func:`~lerobot_ahead.sim.latency.control_segments` as ``env.step`` (so pending actions and the
    latency are what the env will execute). The arm tracks this reference within 7 mm."""
    controller, queue = copy.deepcopy(env.controller), copy.deepcopy(env.latency_queue)
    dt, substep, now = env.control_dt, env.model.opt.timestep, float(env.data.time)
    command = np.array([*goal[:3], yaw, HALF_CLOSED])
    positions = np.empty((math.ceil(duration_s / dt - 1e-9), 3))
    for k in range(len(positions)):
        start = now + k * dt
        queue.push(start, command)
        for segment_command, n_sub in control_segments(queue, start, dt, substep):
            controller.step(segment_command[:3], float(segment_command[3]), n_sub * substep)
        positions[k] = controller.tcp_pose()[0]
    return positions


def first_time_there(positions: np.ndarray, goal: np.ndarray, control_dt: float) -> float:
    """First time [s] the simulated hand counts as blocking at ``goal``: its TCP within THERE_XY_M of it
    horizontally and at most THERE_Z_M above it; inf if never."""
    xy = np.linalg.norm(positions[:, :2] - goal[:2], axis=1)
    there = np.flatnonzero((xy <= THERE_XY_M) & (positions[:, 2] <= goal[2] + THERE_Z_M))
    return float(there[0] + 1) * control_dt if there.size else math.inf


@dataclass(frozen=True)
class InterceptSchedule:
    """What the expert commands while the ball rolls: ``aim`` until episode time ``switch_s``, then ``block``;
    the gripper at ``gripper`` throughout. The plain plan has ``aim == block`` (the blocking point, fingertips
    just above the board, the gripper half closed)."""

    aim: np.ndarray
    block: np.ndarray
    switch_s: float
    gripper: float

    def target_at(self, time_s: float) -> np.ndarray:
        return self.aim if time_s < self.switch_s else self.block


@dataclass(frozen=True)
class KnotSchedule:
    """TCP targets ``targets`` (k, 3) at episode times ``times`` (k,), linearly interpolated (held after the last);
    the gripper at ``gripper`` throughout. The search's second stage (module docstring)."""

    times: np.ndarray
    targets: np.ndarray
    gripper: float

    @property
    def block(self) -> np.ndarray:
        return self.targets[-1]

    def target_at(self, time_s: float) -> np.ndarray:
        return np.array([np.interp(time_s, self.times, self.targets[:, axis]) for axis in range(3)])


@dataclass(frozen=True)
class CopyOutcome:
    """How a schedule played in a physics copy ended: the ball stopped, the gripper touched it at all, and (when
    measured) the smallest distance between the ball and the hand's collision geoms [m]."""

    stopped: bool
    touched: bool
    min_gap_m: float = math.inf


def play_in_copy(
    env: DynamicSceneEnv,
    schedule: InterceptSchedule | KnotSchedule,
    yaw: float,
    horizon_s: float,
    measure_gap: bool = False,
) -> CopyOutcome:
    """Play ``schedule`` in a physics copy of ``env`` from now for ``horizon_s`` (or until the copy's episode ends)."""
    twin = env.physics_copy()
    pairs = hand_ball_geoms(env) if measure_gap else []
    gap, info = math.inf, {"is_success": False}
    for _ in range(min(math.ceil(horizon_s / env.control_dt), env.steps_left())):
        target = schedule.target_at(float(twin.data.time))
        _, _, terminated, truncated, info = twin.step(np.array([*target, yaw, schedule.gripper]))
        if pairs:
            gap = min(gap, hand_ball_gap(env.model, twin.data, pairs))
        if info["is_success"] or terminated or truncated:
            break
    return CopyOutcome(bool(info["is_success"]), twin.success_tracker.contact_time_s is not None, gap)


def hand_ball_geoms(env: DynamicSceneEnv) -> list[tuple[int, int]]:
    """(ball geom, hand geom) id pairs: the target body's geoms against the hand's and fingers' (the gripper
    bodies of the success check)."""
    model = env.model
    hand = {model.body(name).id for name in (HAND_BODY, *FINGER_BODIES)}
    ball = env.scene.target_body()
    ball_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] == ball]
    hand_geoms = [g for g in range(model.ngeom) if model.geom_bodyid[g] in hand]
    return [(b, h) for b in ball_geoms for h in hand_geoms]


def hand_ball_gap(model: mujoco.MjModel, data: mujoco.MjData, pairs: list[tuple[int, int]]) -> float:
    """The smallest signed distance [m] over ``pairs`` (:func:`hand_ball_geoms`) in ``data``; negative on overlap."""
    return min(mujoco.mj_geomDistance(model, data, ball, hand, 1.0, None) for ball, hand in pairs)


class BallBlockExpert:
    """Chooses a blocking plan once per episode, then follows it (module docstring)."""

    def __init__(self) -> None:
        self.schedule: InterceptSchedule | KnotSchedule | None = None
        # Slack of the chosen blocking point by the simulated reach [s]: negative when no point of the
        # path can be reached before the ball (the plan is then the least late one, or a searched one).
        self.plan_slack_s = math.inf
        # The schedules the search played (0 when the plan stops the ball in the physics copy), whether
        # one of them stopped the copied ball, and under how many of the others the gripper touched it at all.
        self.search_rollouts = 0
        self.search_found = False
        self.search_touches = 0
        # The closest the hand came to the ball under the second stage's schedules [m] (inf if it did not run).
        self.search_min_gap_m = math.inf
        self._yaw = 0.0
        self._static = False
        self._z_command = 0.0

    @property
    def block_point(self) -> np.ndarray | None:
        """Where the hand finally blocks (TCP target), None before reset."""
        return None if self.schedule is None else self.schedule.block

    def reset(self, env: DynamicSceneEnv) -> None:
        state = env.privileged_state()
        self._yaw = grasp_yaw(state.motion_direction)
        speed = float(np.linalg.norm(env.predict_object_position(state.time_s + 0.1) - state.object_position)) / 0.1
        self._static = speed < 1e-3
        self.plan_slack_s, self.search_rollouts, self.search_found, self.search_touches = math.inf, 0, False, 0
        self.search_min_gap_m = math.inf
        self._z_command = float(state.object_position[2]) + BALL_RADIUS_M + HOVER_ABOVE_BALL_TOP_M
        if self._static:
            point = state.object_position.copy()
            self.schedule = InterceptSchedule(point, point, 0.0, 0.0)
            return
        goal = self._hand_goal(self._plan(env, state))
        self.schedule = InterceptSchedule(goal, goal, 0.0, HALF_CLOSED)
        if not play_in_copy(env, self.schedule, self._yaw, SEARCH_HORIZON_S).stopped and not self._search(env, state):
            self._refine(env, state)

    def _search(self, env: DynamicSceneEnv, state: PrivilegedState) -> bool:
        """Random two-phase schedules in physics copies until one stops the ball (module docstring); whether one
        did."""
        rng = np.random.default_rng(SEARCH_SEED)
        scene = env.scene
        board_end = BOARD_HALF_LENGTH_M * math.cos(scene.episode.slope_rad) - BOARD_END_MARGIN_M
        along_dir = scene.motion_direction()
        across_dir = np.array([-along_dir[1], along_dir[0], 0.0])
        path = []
        for dt in np.arange(SEARCH_EARLIEST_S, HORIZON_S, PLAN_STEP_S):
            ball = env.predict_object_position(state.time_s + dt)
            if float(np.dot(ball - scene.board_point(0.0), along_dir)) > board_end:
                break
            path.append((float(dt), ball))
        if not path:
            return False
        start = state.tcp_position
        for k in range(SEARCH_ROLLOUTS):
            dt, ball = path[int(rng.integers(len(path)))]
            block = np.array([*ball[:2], self._board_z(ball) + rng.uniform(*SEARCH_FINGERTIPS_ABOVE_BOARD_M)])
            offset = across_dir * rng.uniform(-SEARCH_ACROSS_M, SEARCH_ACROSS_M)
            offset = offset + along_dir * rng.uniform(*SEARCH_ALONG_M)
            block += offset
            line = block - start
            aim = block + line / max(float(np.linalg.norm(line)), 1e-9) * rng.uniform(0.0, SEARCH_AIM_BEYOND_M)
            switch_s = state.time_s + rng.uniform(SEARCH_FIRST_SWITCH_S, dt + SEARCH_EARLIEST_S)
            candidate = InterceptSchedule(aim, block, float(switch_s), float(rng.choice([0.0, HALF_CLOSED])))
            outcome = play_in_copy(env, candidate, self._yaw, SEARCH_HORIZON_S)
            if outcome.stopped:
                self.schedule, self.search_rollouts, self.search_found = candidate, k + 1, True
                return True
            self.search_touches += int(outcome.touched)
        self.search_rollouts = SEARCH_ROLLOUTS
        return False

    def _refine(self, env: DynamicSceneEnv, state: PrivilegedState) -> bool:
        """The cross-entropy method over knot schedules (module docstring), each candidate scored by the closest
        the hand comes to the ball in its physics copy; the first that stops the copied ball is taken."""
        rng = np.random.default_rng(SEARCH_SEED)
        times = state.time_s + np.arange(KNOTS) * KNOT_SPACING_S
        mean = np.tile(self.schedule.block, KNOTS)
        spread = np.full(3 * KNOTS, REFINE_SPREAD_M)
        for _ in range(REFINE_ROUNDS):
            candidates = mean + spread * rng.normal(size=(REFINE_POPULATION, 3 * KNOTS))
            gaps = []
            for candidate in candidates:
                schedule = KnotSchedule(times, candidate.reshape(KNOTS, 3), 0.0)
                outcome = play_in_copy(env, schedule, self._yaw, SEARCH_HORIZON_S, measure_gap=True)
                self.search_rollouts += 1
                self.search_min_gap_m = min(self.search_min_gap_m, outcome.min_gap_m)
                if outcome.stopped:
                    self.schedule, self.search_found = schedule, True
                    return True
                self.search_touches += int(outcome.touched)
                gaps.append(outcome.min_gap_m)
            kept = candidates[np.argsort(gaps)[:REFINE_ELITE]]
            mean, spread = kept.mean(axis=0), kept.std(axis=0) + REFINE_SPREAD_FLOOR_M
        return False

    @staticmethod
    def _board_z(ball: np.ndarray) -> float:
        """Height of the board under the ball's centre (the incline is at most 15 degrees)."""
        return float(ball[2] - BALL_RADIUS_M)

    def _plan(self, env: DynamicSceneEnv, state: PrivilegedState) -> np.ndarray:
        """The earliest blocking point the simulated hand reaches SAFETY_S before the ball, else the least late one.

        Candidates are screened with a lower bound on the reach time (straight line, bang-bang) first: only
        those it cannot rule out are simulated, in time order; when none is in time, in the order of the
        bound's slack until the bound rules out beating the least late simulated one.
        """
        scene = env.scene
        board_end = BOARD_HALF_LENGTH_M * math.cos(scene.episode.slope_rad) - BOARD_END_MARGIN_M
        limits = env.controller.limits
        candidates: list[tuple[float, np.ndarray, float]] = []  # (time from now, ball, upper bound on the slack)
        for dt in np.arange(0.0, HORIZON_S, PLAN_STEP_S):
            ball = env.predict_object_position(state.time_s + dt)
            along = float(np.dot(ball - scene.board_point(0.0), scene.motion_direction()))
            if along > board_end:
                break  # past the board's end
            if np.linalg.norm(clamp_to_reach(ball[:2]) - ball[:2]) > 1e-6:
                continue  # out of reach
            distance = float(np.linalg.norm(self._hand_goal(ball) - state.tcp_position))
            distance = max(distance - math.hypot(THERE_XY_M, THERE_Z_M), 0.0)
            bound = state.latency_s + min_reach_time_s(distance, limits.ee_speed_max_m_s, limits.ee_accel_max_m_s2)
            candidates.append((float(dt), ball, float(dt) - bound))
        simulated: dict[int, float] = {}

        def slack_of(index: int) -> float:
            if index not in simulated:
                dt, ball, _ = candidates[index]
                goal = self._hand_goal(ball)
                positions = simulate_hand(env, goal, self._yaw, dt + LATE_LOOKAHEAD_S)
                simulated[index] = dt - first_time_there(positions, goal, env.control_dt)
            return simulated[index]

        for index, (_, _, bound) in enumerate(candidates):
            if bound >= SAFETY_S and slack_of(index) >= SAFETY_S:
                return self._choose(candidates, index, simulated[index])
        best = None
        for index in sorted(range(len(candidates)), key=lambda i: -candidates[i][2]):
            if best is not None and candidates[index][2] <= simulated[best]:
                break
            slack = slack_of(index)
            if best is None or slack > simulated[best]:
                best = index
        if best is None:
            self.plan_slack_s = -math.inf
            return state.object_position.copy()
        return self._choose(candidates, best, simulated[best])

    def _choose(self, candidates: list[tuple[float, np.ndarray, float]], index: int, slack: float) -> np.ndarray:
        """The blocking point of candidate ``index``, remembering its slack."""
        self.plan_slack_s = slack
        return candidates[index][1]

    def _hand_goal(self, ball: np.ndarray) -> np.ndarray:
        """The TCP target for blocking the ball at ``ball``: above it, fingertips just above the board."""
        return np.array([ball[0], ball[1], self._board_z(ball) + FINGERTIPS_ABOVE_BOARD_M])

    def act(self, env: DynamicSceneEnv) -> np.ndarray:
        assert self.schedule is not None, "call reset(env) first"
        state = env.privileged_state()
        if self._static:
            return self._act_static(env, state)
        target = self.schedule.target_at(state.time_s)
        return self._command(target[:2], float(target[2]), self.schedule.gripper)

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
            assert self.schedule is not None, "call reset(env) first"
            floor = float(self.schedule.block[2])
        return float(np.clip((state.tcp_position[2] - floor) / NOISE_FADE_M, 0.0, 1.0))

    def _command(self, xy: np.ndarray, z: float, gripper: float) -> np.ndarray:
        return np.array([xy[0], xy[1], z, self._yaw, gripper], dtype=np.float32)
