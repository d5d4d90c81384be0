"""LeRobot env configs of the five physical xArm 7 tasks: `--env.type=xarm_rolling_ball` and friends.

Paper: Section 5 "Physical platform" and Appendix B. Each config is registered with LeRobot's
:class:`~lerobot.envs.configs.EnvConfig` registry (so `lerobot-eval --env.type=...` builds it) and
each task is a gymnasium id ``lerobot_ahead/XArm<Task>-v0``. The features are the real robot's:
``observation.state`` (14,) and ``observation.images.front`` as `lerobot-record --robot.type=xarm7`
writes them, and ``action`` (8,) in "joint" or (7,) in "ee" control mode. Bad values fail here.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from lerobot_ahead.envs.configs import DEFAULT_LATENCY_MS, GYM_NAMESPACE
from lerobot_ahead.envs.xarm_tasks.catalog import XARM_TASKS
from lerobot_ahead.envs.xarm_tasks.task import XArmTaskSpec

CAMERA_KEY = "front"
STATE_DIM = 14  # 7 joints, 6 TCP pose values, the gripper


def _features(control_mode: str, image_size: int) -> dict[str, PolicyFeature]:
    action_dim = 8 if control_mode == "joint" else 7
    return {
        ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(action_dim,)),
        "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(STATE_DIM,)),
        f"pixels/{CAMERA_KEY}": PolicyFeature(type=FeatureType.VISUAL, shape=(image_size, image_size, 3)),
    }


@dataclass
class XArmTaskEnvConfig(EnvConfig):
    """Common fields of the xArm 7 twin tasks.

    Attributes:
        control_mode: "joint" (the driver's default, what kinesthetic teaching records) or "ee".
        speed_cm_s: conveyor tasks: one of the lab conveyor's settings 0-25 cm/s in 5 cm/s steps;
            rolling ball: any speed up to 60 cm/s; None draws it per trial (5-25 cm/s on the
            conveyor, 10-30 cm/s for the ball). The launcher tasks take none.
        latency_ms: inference latency in simulated time (default: the paper's 158 ms AHEAD step).
        episode_length: control steps before truncation; None uses the task's default.
        image_size: side of the square camera image (the VLA's 224).
        randomize_cell: per-episode light direction and camera jitter (False: the lab's fixed cell).
    """

    fps: int = 30
    episode_length: int | None = None
    control_mode: str = "joint"
    speed_cm_s: float | None = None
    latency_ms: float = DEFAULT_LATENCY_MS
    image_size: int = 224
    randomize_cell: bool = True
    render_mode: str = "rgb_array"
    features: dict[str, PolicyFeature] = field(default_factory=lambda: _features("joint", 224))
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            f"pixels/{CAMERA_KEY}": f"{OBS_IMAGES}.{CAMERA_KEY}",
        }
    )

    def __post_init__(self) -> None:
        spec = self.task_spec()
        self.task = self.task or spec.gym_task
        if self.control_mode not in ("joint", "ee"):
            raise ValueError(f"--env.control_mode={self.control_mode!r}; use 'joint' or 'ee' (the driver's modes)")
        spec.check_speed(self.speed_cm_s)
        if not self.latency_ms >= 0.0:
            raise ValueError(f"--env.latency_ms={self.latency_ms} must be >= 0 (0 disables the latency model)")
        if self.fps != 30:
            raise ValueError(f"--env.fps={self.fps}: the xArm 7 tasks are controlled at 30 Hz; leave fps at 30")
        if self.image_size < 32 or self.image_size % 16:
            raise ValueError(f"--env.image_size={self.image_size} must be a multiple of 16 (the VLA's patch size)")
        if self.episode_length is not None and self.episode_length <= 0:
            raise ValueError(f"--env.episode_length={self.episode_length} must be a positive number of steps")
        self.features = _features(self.control_mode, self.image_size)

    def task_spec(self) -> XArmTaskSpec:
        return XARM_TASKS[self.type].spec

    @property
    def package_name(self) -> str:
        return GYM_NAMESPACE

    @property
    def gym_kwargs(self) -> dict:
        return {
            "control_mode": self.control_mode,
            "speed_cm_s": self.speed_cm_s,
            "latency_ms": self.latency_ms,
            "image_size": self.image_size,
            "randomize_cell": self.randomize_cell,
            "render_mode": self.render_mode,
            "max_episode_steps": self.episode_length or self.task_spec().episode_length,
        }


@EnvConfig.register_subclass("xarm_conveyor_to_box")
@dataclass
class XArmConveyorToBoxEnvConfig(XArmTaskEnvConfig):
    """Task (ii) "static box, moving object": the ducky rides the conveyor, place it in the box."""


@EnvConfig.register_subclass("xarm_box_on_conveyor")
@dataclass
class XArmBoxOnConveyorEnvConfig(XArmTaskEnvConfig):
    """Task (i) "static object, moving box": place the ducky in the box riding the conveyor."""


@EnvConfig.register_subclass("xarm_paddle_projectile")
@dataclass
class XArmPaddleProjectileEnvConfig(XArmTaskEnvConfig):
    """Task (iii): hit the launched ball away with the paddle between the fingers."""


@EnvConfig.register_subclass("xarm_rolling_ball")
@dataclass
class XArmRollingBallEnvConfig(XArmTaskEnvConfig):
    """Task (iv): stop the rolling ball before it falls off the table edge."""


@EnvConfig.register_subclass("xarm_ballistic_catch")
@dataclass
class XArmBallisticCatchEnvConfig(XArmTaskEnvConfig):
    """Task (v): catch the launched foam ball in the net on the gripper."""


XARM_ENV_CONFIGS: dict[str, type[XArmTaskEnvConfig]] = {
    cfg.get_choice_name(cfg): cfg  # type: ignore[attr-defined]
    for cfg in (
        XArmConveyorToBoxEnvConfig,
        XArmBoxOnConveyorEnvConfig,
        XArmPaddleProjectileEnvConfig,
        XArmRollingBallEnvConfig,
        XArmBallisticCatchEnvConfig,
    )
}


def register_gym_envs() -> None:
    """Register every task as ``lerobot_ahead/XArm<Task>-v0`` (idempotent)."""
    for env_type, task in XARM_TASKS.items():
        gym_id = f"{GYM_NAMESPACE}/{task.spec.gym_task}"
        if gym_id not in gym.registry:
            gym.register(
                id=gym_id,
                entry_point="lerobot_ahead.envs.xarm_tasks.env:make_xarm_task_env",
                max_episode_steps=task.spec.episode_length,
                kwargs={"task": env_type},
            )


register_gym_envs()
