"""LeRobot env configs for the dynamic scenes: `--env.type=dyn_conveyor` and friends.

Paper: Appendix B "Simulation Environments". Each config is a draccus dataclass registered with
LeRobot's :class:`~lerobot.envs.configs.EnvConfig` registry, so `lerobot-eval` and `lerobot-train`
build the env from the command line, and each scene is also a gymnasium id
(``lerobot_ahead/DynConveyor-v0``, ...). Bad values fail here, at config time, naming the field.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gymnasium as gym
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.envs.configs import EnvConfig
from lerobot.utils.constants import ACTION, OBS_IMAGES, OBS_STATE

from lerobot_ahead.envs.scene import SceneSpec
from lerobot_ahead.envs.scenes.beam import BeamScene
from lerobot_ahead.envs.scenes.conveyor import ConveyorScene
from lerobot_ahead.envs.scenes.pole_push import PolePushScene
from lerobot_ahead.envs.scenes.rolling_ball import RollingBallScene

GYM_NAMESPACE = "lerobot_ahead"
CAMERA_KEY = "front"
# Source: the paper's latency table (Appendix A): one AHEAD action step takes ~158 ms end to end on
# an H100; the bare VLA step (its ~70 ms forward plus framework overhead) is ~90 ms. The env default
# is the full step; baselines override it with their own pipeline's figure.
DEFAULT_LATENCY_MS = 158.0


def _default_features(image_size: int) -> dict[str, PolicyFeature]:
    return {
        ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(5,)),
        "agent_pos": PolicyFeature(type=FeatureType.STATE, shape=(12,)),
        f"pixels/{CAMERA_KEY}": PolicyFeature(type=FeatureType.VISUAL, shape=(image_size, image_size, 3)),
    }


@dataclass
class DynamicSceneEnvConfig(EnvConfig):
    """Common fields of the dynamic scenes.

    Attributes:
        speed_cm_s: object speed [cm/s]; ``None`` draws it per episode from the scene's nominal range;
            0 gives the static scene (used to train and check the frozen VLA).
        regime: ``constant``, ``accelerate`` or ``decelerate`` (which ones a scene has: its spec).
        latency_ms: inference latency in simulated time: an action computed from the observation
            of step t takes effect this long after it (default: the paper's 158 ms AHEAD step).
        episode_length: control steps before truncation; ``None`` uses the scene's default.
        image_size: side of the square camera image (the VLA's 224).
        ground_truth_flow: also compute the privileged true optical flow (recording only).
        initial_pose_jitter_rad: a uniform offset of up to this much on each arm joint at reset (0: the
            ready pose every episode). For demonstrations whose first reach starts from varied hand
            positions; evaluation keeps 0.
    """

    fps: int = 30
    episode_length: int | None = None
    speed_cm_s: float | None = None
    regime: str = "constant"
    latency_ms: float = DEFAULT_LATENCY_MS
    image_size: int = 224
    render_mode: str = "rgb_array"
    ground_truth_flow: bool = False
    initial_pose_jitter_rad: float = 0.0
    features: dict[str, PolicyFeature] = field(default_factory=lambda: _default_features(224))
    features_map: dict[str, str] = field(
        default_factory=lambda: {
            ACTION: ACTION,
            "agent_pos": OBS_STATE,
            f"pixels/{CAMERA_KEY}": f"{OBS_IMAGES}.{CAMERA_KEY}",
        }
    )

    def __post_init__(self) -> None:
        spec = self.scene_spec_for_type()
        self.task = self.task or spec.gym_task
        regimes = [r.value for r in spec.regimes]
        if self.regime not in regimes:
            raise ValueError(f"--env.regime={self.regime!r} is not available for {spec.env_type}; use one of {regimes}")
        if self.speed_cm_s is not None and not (0.0 <= self.speed_cm_s <= spec.max_speed_cm_s):
            raise ValueError(
                f"--env.speed_cm_s={self.speed_cm_s} is outside {spec.env_type}'s physical range "
                f"[0, {spec.max_speed_cm_s}] cm/s (nominal {spec.nominal_speed_cm_s[0]}-{spec.nominal_speed_cm_s[1]}); "
                "leave it unset to draw the speed per episode"
            )
        if not self.latency_ms >= 0.0:
            raise ValueError(f"--env.latency_ms={self.latency_ms} must be >= 0 (0 disables the latency model)")
        if self.fps != 30:
            raise ValueError(f"--env.fps={self.fps}: the scenes are controlled at 30 Hz; leave fps at 30")
        if self.image_size < 32 or self.image_size % 16:
            raise ValueError(f"--env.image_size={self.image_size} must be a multiple of 16 (the VLA's patch size)")
        if self.episode_length is not None and self.episode_length <= 0:
            raise ValueError(f"--env.episode_length={self.episode_length} must be a positive number of steps")
        if not 0.0 <= self.initial_pose_jitter_rad <= 0.5:
            raise ValueError(
                f"--env.initial_pose_jitter_rad={self.initial_pose_jitter_rad} must be in [0, 0.5] rad "
                "(larger offsets leave the workspace or reach joint limits)"
            )
        self.features = _default_features(self.image_size)

    def scene_spec_for_type(self) -> SceneSpec:
        raise NotImplementedError

    @property
    def package_name(self) -> str:
        return GYM_NAMESPACE

    @property
    def gym_kwargs(self) -> dict:
        episode_length = self.episode_length or self.scene_spec_for_type().episode_length
        return {
            "speed_cm_s": self.speed_cm_s,
            "regime": self.regime,
            "latency_ms": self.latency_ms,
            "image_size": self.image_size,
            "render_mode": self.render_mode,
            "ground_truth_flow": self.ground_truth_flow,
            "initial_pose_jitter_rad": self.initial_pose_jitter_rad,
            "max_episode_steps": episode_length,  # gym.make's TimeLimit
            "episode_length": episode_length,  # the env's own copy, for the experts' trials
        }


@EnvConfig.register_subclass(ConveyorScene.spec.env_type)
@dataclass
class DynConveyorEnvConfig(DynamicSceneEnvConfig):
    """Conveyor + cup (Appendix B): 5-25 cm/s nominal, up to 40 cm/s for the speed sweep."""

    def scene_spec_for_type(self) -> SceneSpec:
        return ConveyorScene.spec


@EnvConfig.register_subclass(BeamScene.spec.env_type)
@dataclass
class DynBeamEnvConfig(DynamicSceneEnvConfig):
    """Beam + cup (Appendix B): 5-20 cm/s nominal."""

    def scene_spec_for_type(self) -> SceneSpec:
        return BeamScene.spec


@EnvConfig.register_subclass(PolePushScene.spec.env_type)
@dataclass
class DynPolePushEnvConfig(DynamicSceneEnvConfig):
    """Pole push + cup (Appendix B): 8-22 cm/s nominal; regimes constant and decelerate."""

    def scene_spec_for_type(self) -> SceneSpec:
        return PolePushScene.spec


@EnvConfig.register_subclass(RollingBallScene.spec.env_type)
@dataclass
class DynRollingBallEnvConfig(DynamicSceneEnvConfig):
    """Rolling ball (Appendix B): 10-30 cm/s nominal; regimes constant and accelerate (incline)."""

    def scene_spec_for_type(self) -> SceneSpec:
        return RollingBallScene.spec


ENV_CONFIGS: dict[str, type[DynamicSceneEnvConfig]] = {
    spec.env_type: cfg
    for cfg, spec in (
        (DynConveyorEnvConfig, ConveyorScene.spec),
        (DynBeamEnvConfig, BeamScene.spec),
        (DynPolePushEnvConfig, PolePushScene.spec),
        (DynRollingBallEnvConfig, RollingBallScene.spec),
    )
}


def register_gym_envs() -> None:
    """Register every scene as ``lerobot_ahead/<Task>-v0`` (idempotent)."""
    for env_type, cfg in ENV_CONFIGS.items():
        spec = cfg().scene_spec_for_type()
        gym_id = f"{GYM_NAMESPACE}/{spec.gym_task}"
        if gym_id not in gym.registry:
            gym.register(
                id=gym_id,
                entry_point="lerobot_ahead.envs.factory:make_dynamic_scene_env",
                max_episode_steps=spec.episode_length,
                kwargs={"scene": env_type},
            )


register_gym_envs()
