"""`lerobot-ahead-sim-record`: expert episodes into a LeRobotDataset v3, resumable, privileged keys apart."""

import json

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_ahead.envs.configs import DynConveyorEnvConfig
from lerobot_ahead.scripts.sim_record import STATE_FILE, SimDatasetConfig, SimRecordConfig, record


def config(root, episodes, resume=False, video=True, **env):
    return SimRecordConfig(
        env=DynConveyorEnvConfig(speed_cm_s=0.0, latency_ms=0.0, **env),
        dataset=SimDatasetConfig(repo_id="local/test_sim_record", root=str(root), video=video),
        episodes=episodes,
        seed=100,
        resume=resume,
    )


def test_records_resumes_and_reads_back(tmp_path):
    root = tmp_path / "ds"
    record(config(root, 1, ground_truth_flow=True))
    record(config(root, 2, resume=True, ground_truth_flow=True))
    dataset = LeRobotDataset("local/test_sim_record", root=root)
    assert dataset.meta.total_episodes == 2
    assert dataset.meta.fps == 30
    item = dataset[5]
    assert item["observation.images.front"].shape == (3, 224, 224)
    assert item["observation.state"].shape == (12,) and item["action"].shape == (5,)
    assert item["privileged.patch_flow"].shape == (392,)
    assert item["task"] == "pick up the red cup from the conveyor belt"
    ends = [dataset[int(i) - 1]["next.success"].item() for i in dataset.meta.episodes["dataset_to_index"]]
    assert all(ends)  # only successful demonstrations are kept by default
    state = json.loads((root / STATE_FILE).read_text())
    assert state["kept"] == 2 and state["next_attempt"] >= 2
    assert np.isfinite(dataset.hf_dataset["action"][0].numpy()).all()
    card = (root / "README.md").read_text()
    assert "dyn_conveyor" in card and "2 episodes" in card and "privileged.patch_flow" in card


def test_image_frames_instead_of_video_read_back_as_recorded(tmp_path):
    root = tmp_path / "ds"
    record(config(root, 1, video=False))
    record(config(root, 2, resume=True, video=False))  # resumes into the same image dataset
    dataset = LeRobotDataset("local/test_sim_record", root=root)
    assert dataset.meta.total_episodes == 2
    assert dataset.meta.video_keys == [] and dataset.meta.image_keys == ["observation.images.front"]
    frame = dataset[3]["observation.images.front"]
    assert frame.shape == (3, 224, 224) and frame.dtype == torch.float32
    assert 0.0 <= frame.min() < frame.max() <= 1.0  # a rendered scene, not a blank frame


def test_resume_with_another_env_config_is_refused(tmp_path):
    root = tmp_path / "ds"
    record(config(root, 1))
    with pytest.raises(ValueError, match="different env config"):
        record(
            SimRecordConfig(
                env=DynConveyorEnvConfig(speed_cm_s=10.0, latency_ms=0.0),
                dataset=SimDatasetConfig(repo_id="local/test_sim_record", root=str(root)),
                episodes=2,
                resume=True,
            )
        )
    assert LeRobotDataset("local/test_sim_record", root=root).meta.total_episodes == 1  # untouched


def test_existing_root_without_resume_is_refused(tmp_path):
    root = tmp_path / "ds"
    root.mkdir()
    with pytest.raises(FileExistsError, match="--resume=true"):
        record(config(root, 1))


def test_dart_noise_moves_the_arm_but_labels_stay_the_experts(tmp_path):
    """--action_noise_m: the env executes a perturbed target; the dataset keeps the expert's clean action."""
    clean, noisy = tmp_path / "clean", tmp_path / "noisy"
    record(config(clean, 1))
    cfg = config(noisy, 1)
    cfg.action_noise_m, cfg.keep_failed = 0.03, True  # 3 cm of drift may spoil the grasp: keep the episode anyway
    record(cfg)
    a, b = (LeRobotDataset("local/test_sim_record", root=root) for root in (clean, noisy))
    first_a, first_b = a[0], b[0]
    np.testing.assert_array_equal(first_a["observation.state"].numpy(), first_b["observation.state"].numpy())
    np.testing.assert_allclose(first_a["action"].numpy(), first_b["action"].numpy())  # same state, same clean label
    later = min(a.meta.total_frames, b.meta.total_frames) - 1
    assert not np.allclose(a[later]["observation.state"].numpy()[:3], b[later]["observation.state"].numpy()[:3])
    state = json.loads((noisy / STATE_FILE).read_text())
    assert state["action_noise"] == {"std_m": 0.03, "tau_s": 0.5}
    resumed = config(noisy, 2, resume=True)  # no noise requested: refused, the recording's noise is named
    resumed.keep_failed = True
    with pytest.raises(ValueError, match="execution noise"):
        record(resumed)
    resumed.action_noise_m, resumed.action_noise_reach_s = 0.03, 1.0  # the same noise, but only during the reach
    with pytest.raises(ValueError, match="execution noise"):
        record(resumed)
    with pytest.raises(ValueError, match="action_noise_m"):
        SimRecordConfig(env=DynConveyorEnvConfig(), dataset=SimDatasetConfig(repo_id="local/x"), action_noise_m=-1.0)
    with pytest.raises(ValueError, match="action_noise_reach_s"):
        SimRecordConfig(
            env=DynConveyorEnvConfig(), dataset=SimDatasetConfig(repo_id="local/x"), action_noise_reach_s=-1.0
        )


def test_resume_reads_env_fields_added_later_as_their_defaults(tmp_path):
    """A recording whose state file predates an env field (initial_pose_jitter_rad) still resumes."""
    from lerobot_ahead.scripts.sim_record import RecordingState

    (tmp_path / "meta").mkdir()
    cfg = SimRecordConfig(env=DynConveyorEnvConfig(speed_cm_s=0.0), dataset=SimDatasetConfig(repo_id="local/x"))
    state = RecordingState(tmp_path, cfg)
    state.kept = state.next_attempt = 3
    state.save()
    saved = json.loads((tmp_path / STATE_FILE).read_text())
    del saved["env"]["initial_pose_jitter_rad"]
    (tmp_path / STATE_FILE).write_text(json.dumps(saved))
    resumed = RecordingState(tmp_path, cfg)
    resumed.load()
    assert resumed.kept == 3
    jittered_env = DynConveyorEnvConfig(speed_cm_s=0.0, initial_pose_jitter_rad=0.2)
    jittered = SimRecordConfig(env=jittered_env, dataset=SimDatasetConfig(repo_id="local/x"))
    with pytest.raises(ValueError, match="different env config"):
        RecordingState(tmp_path, jittered).load()


KILLED_RECORDING = """
import os, signal, sys
from lerobot_ahead.envs.configs import DynConveyorEnvConfig
from lerobot_ahead.scripts import sim_record

real, attempts = sim_record.record_episode, []

def killed_on_the_fourth_attempt(*args, **kwargs):
    attempts.append(1)
    if len(attempts) == 4:
        os.kill(os.getpid(), signal.SIGKILL)  # no finally, no finalize: files left half-written
    return real(*args, **kwargs)

sim_record.record_episode = killed_on_the_fourth_attempt
sim_record.record(sim_record.SimRecordConfig(
    env=DynConveyorEnvConfig(speed_cm_s=0.0, latency_ms=0.0),
    dataset=sim_record.SimDatasetConfig(repo_id="local/test_sim_record", root=sys.argv[1]),
    episodes=4, seed=100, keep_failed=True, checkpoint_every=2,
))
"""


def test_a_killed_recording_resumes_from_its_last_checkpoint(tmp_path):
    """SIGKILL after 3 episodes (checkpoint at 2): resume drops the third's unreadable files and records it again."""
    import subprocess
    import sys

    root = tmp_path / "ds"
    killed = subprocess.run([sys.executable, "-c", KILLED_RECORDING, str(root)], capture_output=True, timeout=300)
    assert killed.returncode == -9, killed.stderr.decode()[-2000:]
    assert json.loads((root / STATE_FILE).read_text())["kept"] == 2  # the state is the checkpoint's
    cfg = config(root, 4, resume=True)
    cfg.keep_failed, cfg.checkpoint_every = True, 2
    record(cfg)
    dataset = LeRobotDataset("local/test_sim_record", root=root)
    assert dataset.meta.total_episodes == 4
    assert {int(i) for i in dataset.hf_dataset["episode_index"]} == {0, 1, 2, 3}
    assert dataset[dataset.meta.total_frames - 1]["observation.images.front"].shape == (3, 224, 224)
    fresh = tmp_path / "fresh"  # the same seeds recorded in one go give the same episodes
    uninterrupted = config(fresh, 4)
    uninterrupted.keep_failed = True
    record(uninterrupted)
    reference = LeRobotDataset("local/test_sim_record", root=fresh)
    actions = [np.stack([np.asarray(a) for a in ds.hf_dataset["action"]]) for ds in (dataset, reference)]
    np.testing.assert_array_equal(*actions)


def test_sigterm_stops_the_recording_finalized(tmp_path, monkeypatch):
    """`kill <pid>` stops like Ctrl-C: the episodes so far are finalized and the recording resumes."""
    import os
    import signal

    from lerobot_ahead.scripts import sim_record

    real, attempts = sim_record.record_episode, []

    def terminated_on_the_second_attempt(*args, **kwargs):
        attempts.append(1)
        if len(attempts) == 2:
            os.kill(os.getpid(), signal.SIGTERM)
        return real(*args, **kwargs)

    monkeypatch.setattr(sim_record, "record_episode", terminated_on_the_second_attempt)
    root = tmp_path / "ds"
    with pytest.raises(KeyboardInterrupt, match="SIGTERM"):
        record(config(root, 3))
    assert LeRobotDataset("local/test_sim_record", root=root).meta.total_episodes == 1
    monkeypatch.setattr(sim_record, "record_episode", real)
    record(config(root, 2, resume=True))
    assert LeRobotDataset("local/test_sim_record", root=root).meta.total_episodes == 2


def test_a_recording_killed_before_checkpoints_existed_is_named(tmp_path):
    from lerobot_ahead.scripts.sim_record import RecordingState

    cfg = config(tmp_path, 10, resume=True)
    (tmp_path / "meta").mkdir()
    state = RecordingState(tmp_path, cfg)
    state.kept = state.next_attempt = 9
    state.save()
    saved = json.loads((tmp_path / STATE_FILE).read_text())
    del saved["checkpoint"]  # a state file of the earlier format, with no meta/episodes beside it
    (tmp_path / STATE_FILE).write_text(json.dumps(saved))
    with pytest.raises(RuntimeError, match="cannot be resumed; delete it"):
        record(cfg)


def _policy_config(path):
    from lerobot.configs.policies import PreTrainedConfig

    policy = PreTrainedConfig.from_pretrained(path)
    policy.pretrained_path = path
    return policy


def test_expert_labelled_policy_episodes_keep_the_experts_labels(tmp_path, tiny_act_policy):
    """--label_with_expert (DAgger): the policy drives, the recorded action is the expert's for the visited
    state; with --expert_execute_prob=1 the episode is exactly the expert's own recording."""

    def dagger(root, prob, **extra):
        cfg = SimRecordConfig(
            env=DynConveyorEnvConfig(speed_cm_s=0.0, latency_ms=0.0, episode_length=40),
            dataset=SimDatasetConfig(repo_id="local/test_sim_record", root=str(root)),
            episodes=1,
            seed=100,
            policy=_policy_config(tiny_act_policy),
            label_with_expert=True,
            expert_execute_prob=prob,
            **extra,
        )
        record(cfg)
        return LeRobotDataset("local/test_sim_record", root=root)

    expert_cfg = config(tmp_path / "expert", 1, episode_length=40)
    expert_cfg.keep_failed = True  # 40 steps are too few to lift: keep it anyway, to compare step by step
    record(expert_cfg)
    expert = LeRobotDataset("local/test_sim_record", root=tmp_path / "expert")
    driven = dagger(tmp_path / "driven", 0.0)  # an untrained policy: it fails, and the episode is kept
    same = dagger(tmp_path / "same", 1.0)
    assert driven.meta.total_episodes == 1 and not driven[driven.meta.total_frames - 1]["next.success"].item()
    expert_actions = expert.hf_dataset["action"]
    np.testing.assert_allclose(driven[0]["action"].numpy(), expert_actions[0].numpy())  # same state, same label
    later = driven.meta.total_frames - 1
    tcp = [dataset[later]["observation.state"].numpy()[:3] for dataset in (driven, expert)]
    assert not np.allclose(*tcp)  # the policy, not the expert, moved the arm
    np.testing.assert_allclose(
        np.stack(same.hf_dataset["action"]), np.stack(expert_actions), atol=1e-6
    )  # beta = 1: the expert executes every step
    state = json.loads((tmp_path / "driven" / STATE_FILE).read_text())
    assert state["labelling"] == {"label_with_expert": True, "expert_execute_prob": 0.0}
    resumed = config(tmp_path / "driven", 2, resume=True, episode_length=40)
    with pytest.raises(ValueError, match="other labelling"):
        record(resumed)
    dataset = SimDatasetConfig(repo_id="local/x")
    with pytest.raises(ValueError, match=r"--policy\.path"):
        SimRecordConfig(env=DynConveyorEnvConfig(), dataset=dataset, label_with_expert=True)
    with pytest.raises(ValueError, match="expert_execute_prob"):
        SimRecordConfig(env=DynConveyorEnvConfig(), dataset=dataset, expert_execute_prob=2.0)


def test_holding_expert_stops_the_arm_while_the_cup_moves_on(tmp_path):
    """--expert_hold_after_s: the expert's commands until a seeded random time, then the last one repeated."""
    root = tmp_path / "hold"
    cfg = SimRecordConfig(
        env=DynConveyorEnvConfig(speed_cm_s=15.0, latency_ms=0.0, episode_length=60),
        dataset=SimDatasetConfig(repo_id="local/test_sim_record", root=str(root)),
        episodes=1,
        seed=100,
        keep_failed=True,
        expert_hold_after_s=[0.5, 0.8],
    )
    record(cfg)
    dataset = LeRobotDataset("local/test_sim_record", root=root)
    actions = dataset.hf_dataset.with_format("numpy")["action"]
    actions = np.stack(actions)
    cup = np.stack(dataset.hf_dataset.with_format("numpy")["privileged.object_position"])
    changes = np.flatnonzero(np.abs(np.diff(actions, axis=0)).max(1) > 0)
    hold = int(changes[-1]) + 1  # the first held step
    assert 15 <= hold <= 24  # 0.5-0.8 s at 30 Hz
    np.testing.assert_array_equal(actions[hold:], np.repeat(actions[hold : hold + 1], len(actions) - hold, 0))
    assert np.linalg.norm(cup[-1] - cup[hold]) > 0.05  # the belt carried the cup on (15 cm/s for over 1 s)
    state = json.loads((root / STATE_FILE).read_text())
    assert state["labelling"] == {"expert_hold_after_s": [0.5, 0.8]}
    again = tmp_path / "again"  # the same seed holds at the same step
    cfg.dataset = SimDatasetConfig(repo_id="local/test_sim_record", root=str(again))
    record(cfg)
    np.testing.assert_array_equal(
        np.stack(LeRobotDataset("local/test_sim_record", root=again).hf_dataset.with_format("numpy")["action"]), actions
    )
    for bad in ([1.0], [2.0, 1.0], [-0.1, 1.0]):
        with pytest.raises(ValueError, match="expert_hold_after_s"):
            SimRecordConfig(
                env=DynConveyorEnvConfig(), dataset=SimDatasetConfig(repo_id="local/x"), expert_hold_after_s=bad
            )
