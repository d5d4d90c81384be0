"""DART execution noise (lerobot_ahead/scripts/execution_noise.py) and the experts' fade near the grasp."""

import gymnasium as gym
import numpy as np
import pytest

import lerobot_ahead  # noqa: F401
from lerobot_ahead.envs.configs import DynConveyorEnvConfig
from lerobot_ahead.experts.pick_expert import Phase, PickExpert
from lerobot_ahead.scripts.execution_noise import ExecutionNoise, NoiseSettings


def test_offset_stream_is_the_seeds_and_scaled_only_on_xyz():
    action = np.array([0.5, 0.0, 0.3, 0.1, 1.0], np.float32)
    a, b, c = (ExecutionNoise(NoiseSettings(0.01, 0.5), 1 / 30, seed) for seed in (3, 3, 4))
    runs = [np.stack([n.perturb(action) for _ in range(90)]) for n in (a, b, c)]
    np.testing.assert_array_equal(runs[0], runs[1])
    assert not np.allclose(runs[0], runs[2])
    np.testing.assert_array_equal(runs[0][:, 3:], np.tile(action[3:], (90, 1)))  # yaw and gripper untouched
    offsets = runs[0][:, :3] - action[:3]
    assert 0.002 < offsets.std() < 0.03  # ~1 cm std
    lag1 = np.mean([np.corrcoef(offsets[:-1, k], offsets[1:, k])[0, 1] for k in range(3)])
    assert lag1 > 0.8  # an OU process with tau 0.5 s at 30 Hz: exp(-1/15) = 0.94
    half = ExecutionNoise(NoiseSettings(0.01, 0.5), 1 / 30, 3)
    np.testing.assert_allclose(half.perturb(action, lambda: 0.5)[:3] - action[:3], 0.5 * offsets[0], atol=1e-6)
    assert ExecutionNoise(NoiseSettings(), 1 / 30, 3).perturb(action) is action
    with pytest.raises(ValueError, match="correlation time"):
        NoiseSettings(0.01, 0.0)


def test_pick_expert_fades_the_noise_out_for_the_grasp():
    env = gym.make(DynConveyorEnvConfig(speed_cm_s=0.0).gym_id, disable_env_checker=True)
    env.reset(seed=3)
    scene_env = env.unwrapped
    expert = PickExpert()
    expert.reset(scene_env)
    assert expert.execution_noise_scale(scene_env) == 1.0  # at home, far above the cup
    scales, phases = [], []
    for _ in range(300):
        _, _, terminated, truncated, _ = env.step(expert.act(scene_env))
        scales.append(expert.execution_noise_scale(scene_env))
        phases.append(expert.phase)
        if terminated or truncated:
            break
    closing = [s for s, p in zip(scales, phases, strict=True) if p in (Phase.CLOSE, Phase.LIFT)]
    assert closing and max(closing) == 0.0
    assert min(s for s, p in zip(scales, phases, strict=True) if p is Phase.DESCEND) < 0.3  # low: little noise
    env.close()


def test_reach_window_keeps_the_stream_then_ramps_it_to_zero():
    action = np.array([0.5, 0.0, 0.3, 0.1, 1.0], np.float32)
    dt = 1 / 30
    always, reach = ExecutionNoise(NoiseSettings(0.02), dt, 5), ExecutionNoise(NoiseSettings(0.02, reach_s=1.0), dt, 5)
    full = np.stack([always.perturb(action) for _ in range(90)])[:, :3] - action[:3]
    windowed = np.stack([reach.perturb(action) for _ in range(90)])[:, :3] - action[:3]
    np.testing.assert_array_equal(windowed[:31], full[:31])  # the same offsets during the first second
    ramp = windowed[31:46] / full[31:46]  # then a linear fade over 0.5 s ...
    assert np.all(np.diff(ramp[:, 0]) < 0) and 0.9 < ramp[0, 0] < 1.0
    np.testing.assert_allclose(ramp, ramp[:, :1].repeat(3, 1), atol=1e-4)  # ... the same on x, y, z
    np.testing.assert_array_equal(windowed[47:], 0.0)  # ... and no noise after it
    with pytest.raises(ValueError, match="reach time"):
        NoiseSettings(0.01, reach_s=-1.0)
