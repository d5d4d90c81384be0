"""The four dynamic scenes as gymnasium envs: spaces, seeding, motion law, latency, configs."""

import gymnasium as gym
import numpy as np
import pytest

import lerobot_ahead  # noqa: F401  (registers the gym ids)
from lerobot_ahead.envs.configs import (
    DynBeamEnvConfig,
    DynConveyorEnvConfig,
    DynPolePushEnvConfig,
    DynRollingBallEnvConfig,
)

CONFIGS = [DynConveyorEnvConfig, DynBeamEnvConfig, DynPolePushEnvConfig, DynRollingBallEnvConfig]


def make(cfg_cls, **overrides):
    cfg = cfg_cls(**overrides)
    return gym.make(cfg.gym_id, disable_env_checker=True, **cfg.gym_kwargs)


def hold_action(env) -> np.ndarray:
    state = env.unwrapped.privileged_state()
    return np.array([*state.tcp_position, state.tcp_yaw, 0.0], np.float32)


@pytest.mark.parametrize("cfg_cls", CONFIGS)
def test_observation_matches_the_declared_features(cfg_cls):
    env = make(cfg_cls)
    obs, info = env.reset(seed=3)
    assert obs["pixels"]["front"].shape == (224, 224, 3) and obs["pixels"]["front"].dtype == np.uint8
    assert obs["agent_pos"].shape == (12,) and obs["agent_pos"].dtype == np.float32
    assert env.observation_space.contains(obs)
    assert info["is_success"] is False
    cfg = cfg_cls()
    assert cfg.features["pixels/front"].shape == (224, 224, 3)
    assert env.unwrapped.task_description and env.unwrapped.task == env.unwrapped.task_description
    env.close()


@pytest.mark.parametrize("cfg_cls", CONFIGS)
def test_same_seed_same_episode_different_seed_different_episode(cfg_cls):
    rollouts = []
    for seed in (11, 11, 12):
        env = make(cfg_cls)
        obs, _ = env.reset(seed=seed)
        frames, states = [obs["pixels"]["front"]], [obs["agent_pos"]]
        action = hold_action(env)
        action[2] -= 0.1  # move a little so the arm's dynamics are part of what must repeat
        for _ in range(8):
            obs, *_ = env.step(action)
            frames.append(obs["pixels"]["front"])
            states.append(obs["agent_pos"])
        rollouts.append((np.stack(frames), np.stack(states), env.unwrapped.privileged_state().object_position))
        env.close()
    for a, b in zip(rollouts[0], rollouts[1], strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(rollouts[0][0], rollouts[2][0])


@pytest.mark.parametrize("cfg_cls", CONFIGS)
def test_object_follows_its_motion_law(cfg_cls):
    env = make(cfg_cls, speed_cm_s=15.0)
    env.reset(seed=5)
    action = hold_action(env)
    for _ in range(20):
        env.step(action)
    before = env.unwrapped.privileged_state()
    for _ in range(10):
        env.step(action)
    state = env.unwrapped.privileged_state()
    predicted = env.unwrapped.predict_object_position(state.time_s)
    assert np.linalg.norm(state.object_position - predicted) < 0.01
    # Mean speed over the last 1/3 s (a pushed cup's contact makes its instantaneous speed jitter).
    speed = np.linalg.norm((state.object_position - before.object_position)[:2]) / (state.time_s - before.time_s)
    assert speed == pytest.approx(0.15, abs=0.01)
    env.close()


@pytest.mark.parametrize("cfg_cls", CONFIGS)
def test_static_scene_does_not_move(cfg_cls):
    env = make(cfg_cls, speed_cm_s=0.0)
    env.reset(seed=2)
    start = env.unwrapped.privileged_state().object_position
    action = hold_action(env)
    for _ in range(20):
        env.step(action)
    np.testing.assert_allclose(env.unwrapped.privileged_state().object_position, start, atol=2e-3)
    env.close()


def test_acceleration_regime_speeds_the_belt_up():
    env = make(DynConveyorEnvConfig, speed_cm_s=10.0, regime="accelerate")
    env.reset(seed=4)
    action = hold_action(env)
    speeds = []
    for _ in range(60):
        env.step(action)
        speeds.append(np.linalg.norm(env.unwrapped.privileged_state().object_velocity[:2]))
    assert speeds[-1] > speeds[5] + 0.02
    env.close()


def test_latency_delays_the_command_by_the_configured_time():
    """100 ms at 30 Hz: the commands of steps 0-2 take effect at 100, 133, 167 ms of simulated time."""
    env = make(DynConveyorEnvConfig, speed_cm_s=0.0, latency_ms=100.0)
    env.reset(seed=0)
    controller = env.unwrapped.controller
    start = controller.q_ref.copy()
    far = hold_action(env)
    far[1] += 0.3
    for step in range(3):
        env.step(far)
        if step < 2:  # the first command acts at t = 100 ms, i.e. in the 4th step (t in [100, 133) ms)
            np.testing.assert_array_equal(controller.q_ref, start)
    env.step(far)
    assert np.abs(controller.q_ref - start).max() > 0
    env.close()


def test_zero_latency_acts_in_the_same_step():
    env = make(DynConveyorEnvConfig, speed_cm_s=0.0, latency_ms=0.0)
    env.reset(seed=0)
    start = env.unwrapped.controller.q_ref.copy()
    far = hold_action(env)
    far[1] += 0.3
    env.step(far)
    assert np.abs(env.unwrapped.controller.q_ref - start).max() > 0
    env.close()


def test_nan_action_is_refused_with_a_clear_message():
    env = make(DynConveyorEnvConfig)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="5 finite numbers"):
        env.step(np.array([np.nan, 0, 0, 0, 0], np.float32))
    env.close()


@pytest.mark.parametrize(
    ("cfg_cls", "overrides", "message"),
    [
        (DynConveyorEnvConfig, {"speed_cm_s": -1.0}, "speed_cm_s"),
        (DynConveyorEnvConfig, {"speed_cm_s": 45.0}, r"\[0, 40.0\]"),
        (DynBeamEnvConfig, {"speed_cm_s": 31.0}, "physical range"),
        (DynConveyorEnvConfig, {"regime": "wobble"}, r"\['constant', 'accelerate', 'decelerate'\]"),
        (DynPolePushEnvConfig, {"regime": "accelerate"}, r"\['constant', 'decelerate'\]"),
        (DynRollingBallEnvConfig, {"regime": "decelerate"}, r"\['constant', 'accelerate'\]"),
        (DynConveyorEnvConfig, {"latency_ms": -5.0}, "latency_ms"),
        (DynConveyorEnvConfig, {"image_size": 100}, "image_size"),
    ],
)
def test_bad_config_fails_at_config_time_naming_the_field(cfg_cls, overrides, message):
    with pytest.raises(ValueError, match=message):
        cfg_cls(**overrides)


def test_initial_pose_jitter_moves_the_start_hand_but_not_the_scene():
    """--env.initial_pose_jitter_rad: a seeded start pose around the ready pose; the scene is the same."""
    home, jittered, again = (
        make(DynConveyorEnvConfig, speed_cm_s=0.0, initial_pose_jitter_rad=j) for j in (0.0, 0.3, 0.3)
    )
    starts = []
    for env in (home, jittered, again):
        env.reset(seed=7)
        starts.append(env.unwrapped.privileged_state())
        env.close()
    np.testing.assert_array_equal(starts[0].object_position, starts[1].object_position)
    assert np.linalg.norm(starts[1].tcp_position - starts[0].tcp_position) > 0.01
    np.testing.assert_array_equal(starts[1].tcp_position, starts[2].tcp_position)
    with pytest.raises(ValueError, match="initial_pose_jitter_rad"):
        DynConveyorEnvConfig(initial_pose_jitter_rad=1.0)


def test_oracle_frame_aside_observes_the_real_frame_and_keeps_the_oracles():
    """oracle_frame_aside (benchmarks/policy_success.py --oracle-splice): the observation is the frame without a
    lead, pixel for pixel, and ``oracle_frame`` the one with the lead."""
    frames = {}
    for name, lead, aside in (("real", 0.0, False), ("oracle", 0.5, False), ("aside", 0.5, True)):
        env = make(DynConveyorEnvConfig, speed_cm_s=20.0)
        env.unwrapped.oracle_object_lead_s, env.unwrapped.oracle_frame_aside = lead, aside
        env.reset(seed=7)
        obs, *_ = env.step(hold_action(env))
        frames[name] = obs["pixels"]["front"]
        frames[name + "_kept"] = env.unwrapped.oracle_frame
        env.close()
    np.testing.assert_array_equal(frames["aside"], frames["real"])
    np.testing.assert_array_equal(frames["aside_kept"], frames["oracle"])
    assert frames["real_kept"] is None and np.abs(frames["oracle"].astype(int) - frames["real"]).sum() > 0


def test_oracle_lead_renders_the_object_ahead_and_leaves_the_physics_alone():
    """The privileged ceiling render (benchmarks/policy_success.py --oracle-object-lead-s): the cup's pixels
    move along its path, the physics and the rest of the frame do not; a static cup renders as it is."""
    rollouts = []
    for lead in (0.0, 0.5):
        env = make(DynConveyorEnvConfig, speed_cm_s=20.0)
        env.unwrapped.oracle_object_lead_s = lead
        obs, _ = env.reset(seed=7)
        action = hold_action(env)
        for _ in range(3):
            obs, *_ = env.step(action)
        rollouts.append((obs["pixels"]["front"].astype(int), obs["agent_pos"], env.unwrapped.privileged_state()))
        env.close()
    (real, state_real, truth), (ahead, state_ahead, truth_ahead) = rollouts
    np.testing.assert_array_equal(state_real, state_ahead)
    np.testing.assert_array_equal(truth.object_position, truth_ahead.object_position)
    changed = np.abs(real - ahead).sum(axis=2) > 30
    assert 20 < changed.sum() < 0.05 * changed.size  # the cup (and its shadow), not the scene

    # Red cup pixels: their centroid moves the way the belt carries the cup.
    def red_centroid(img):
        mask = (img[..., 0] > 120) & (img[..., 1] < 60) & (img[..., 2] < 60)
        return np.argwhere(mask).mean(axis=0)

    assert np.linalg.norm(red_centroid(ahead) - red_centroid(real)) > 5  # px
    # A lead chosen per step (--oracle-lead-full-distance-cm): the full lead at or beyond that distance of the
    # hand from the cup, in proportion nearer.
    env = make(DynConveyorEnvConfig, speed_cm_s=20.0)
    env.reset(seed=7)
    scene_env = env.unwrapped
    scene_env.oracle_object_lead_s = 0.5
    state = scene_env.privileged_state()
    distance = float(np.linalg.norm(state.object_position[:2] - state.tcp_position[:2]))
    assert scene_env._oracle_lead_now() == 0.5  # no full distance: fixed
    scene_env.oracle_lead_full_distance_m = distance / 2
    assert scene_env._oracle_lead_now() == 0.5
    scene_env.oracle_lead_full_distance_m = distance * 4
    assert scene_env._oracle_lead_now() == pytest.approx(0.125)
    env.close()
    static = make(DynConveyorEnvConfig, speed_cm_s=0.0)
    static.reset(seed=7)
    plain = static.unwrapped._render_frame()
    static.unwrapped.oracle_object_lead_s = 0.5
    np.testing.assert_array_equal(static.unwrapped._render_frame(), plain)
    static.close()


@pytest.mark.parametrize("cfg_cls", [DynConveyorEnvConfig, DynBeamEnvConfig])
def test_supports_stand_on_the_table_at_every_height(cfg_cls):
    """The conveyor's housing and the beam's posts run from under the support down into the table at both
    ends of its height range (the beam: its one fixed height), and never touch anything."""
    import mujoco

    from lerobot_ahead.envs.scenes.beam import BEAM_TOP_M, POSTS
    from lerobot_ahead.envs.scenes.conveyor import BELT_HEIGHT_RANGE_M
    from lerobot_ahead.sim.scene_builder import TABLE_TOP_Z

    heights = BELT_HEIGHT_RANGE_M if cfg_cls is DynConveyorEnvConfig else (BEAM_TOP_M,)
    env = make(cfg_cls, speed_cm_s=0.0)
    env.reset(seed=3)
    scene, model, data = env.unwrapped.scene, env.unwrapped.model, env.unwrapped.data
    geoms = scene.support_geoms(model)
    assert len(geoms) == (1 if cfg_cls is DynConveyorEnvConfig else POSTS)
    track = model.body(scene.track_body).id
    for height in heights:
        model.body_pos[track][2] = height
        mujoco.mj_forward(model, data)
        for g in geoms:
            top, bottom = data.geom_xpos[g][2] + model.geom_size[g][2], data.geom_xpos[g][2] - model.geom_size[g][2]
            assert bottom < TABLE_TOP_Z - 0.005 and height - 0.05 < top < height
            assert model.geom_contype[g] == 0 and model.geom_conaffinity[g] == 0
    env.close()
