"""`lerobot-ahead-enrich-motion`: motion features as LeRobotDataset columns (paper Section 4.1, Appendix A).

Source datasets are tiny: synthetic textures moving by a known amount (units), and a short recording of
the conveyor scene (the simulator's true flow). Each episode of the synthetic source has its own video
file, so one can be corrupted without touching the others, and each forms its own assembly group.
"""

import json
import sys

import numpy as np
import pandas as pd
import pytest
from lerobot.datasets.aggregate import aggregate_datasets
from lerobot.datasets.lerobot_dataset import LeRobotDataset

from lerobot_ahead.datasets import (
    EpisodeDecodeError,
    NoVideoFeaturesError,
    OutputExistsError,
    SourceDatasetNotFoundError,
    StagingMismatchError,
    stream_patch_motion,
)
from lerobot_ahead.datasets.motion_enrichment import (
    EnrichMotionConfig,
    OutputDatasetConfig,
    SourceDatasetConfig,
    enrich_motion,
    main,
)
from lerobot_ahead.datasets.shard_executors import ExecutorConfig, slurm_executors
from lerobot_ahead.datasets.shard_plan import Plan, StagingLayout, video_file_groups
from lerobot_ahead.envs.configs import DynConveyorEnvConfig
from lerobot_ahead.motion import episode_patch_motion, make_flow_estimator
from lerobot_ahead.motion.synthetic import translating_sequence
from lerobot_ahead.scripts.sim_record import SimDatasetConfig, SimRecordConfig, record

FPS = 30
FRAMES = 12
FRONT, WRIST = "observation.images.front", "observation.images.wrist"
V_FRONT, A_FRONT = "observation.motion.front.velocity", "observation.motion.front.acceleration"
V_WRIST = "observation.motion.wrist.velocity"


def front_shift(t):
    """Accelerating translation along x: the flow into frame t is 1 + 0.5 * (t - 0.5) px, so
    A = 0.5 px/frame^2 = 450 px/s^2 at 30 fps."""
    return 1.0 * t + 0.25 * t * t


@pytest.fixture(scope="module")
def synthetic_source(tmp_path_factory):
    """3 episodes x 12 frames; front 224x224 moving right and accelerating, wrist 160x192 moving down
    1 px/frame (1.4 px/frame once resized to 224x224). One video file per episode and camera."""
    root = tmp_path_factory.mktemp("synthetic") / "source"
    video = {"dtype": "video", "names": ["height", "width", "channels"]}
    features = {
        FRONT: {**video, "shape": (224, 224, 3)},
        WRIST: {**video, "shape": (160, 192, 3)},
        "observation.state": {"dtype": "float32", "shape": (2,), "names": None},
        "action": {"dtype": "float32", "shape": (2,), "names": None},
    }
    dataset = LeRobotDataset.create(
        "local/synthetic", fps=FPS, features=features, root=root, video_files_size_in_mb=0.001
    )
    for episode in range(3):
        front = translating_sequence(224, 224, [(front_shift(t), 0.0) for t in range(FRAMES)], seed=episode)
        wrist = translating_sequence(160, 192, [(0.0, 1.0 * t) for t in range(FRAMES)], seed=10 + episode)
        for t in range(FRAMES):
            state = np.array([episode, t], np.float32)
            frame = {FRONT: front[t], WRIST: wrist[t], "observation.state": state, "action": state}
            dataset.add_frame({**frame, "task": f"task {episode % 2}"})
        dataset.save_episode()
    dataset.finalize()
    return root


def config(source, tmp_path, **overrides):
    executor = overrides.pop("executor", ExecutorConfig(workers=1))
    return EnrichMotionConfig(
        dataset=SourceDatasetConfig(repo_id="local/synthetic", root=str(source)),
        output=OutputDatasetConfig(root=str(tmp_path / "out")),
        episodes_per_shard=1,
        executor=executor,
        **overrides,
    )


def interior(values, rows=slice(2, 12), cols=slice(2, 12)):
    """Entries of the patches away from the image border, (T, n, 2)."""
    grid = np.asarray(values).reshape(len(values), 14, 14, 2)
    return grid[:, rows, cols].reshape(len(values), -1, 2)


def test_features_shapes_units_stats_and_metadata(synthetic_source, tmp_path):
    output = enrich_motion(config(synthetic_source, tmp_path, estimator_params={"preset": "medium"}))
    dataset = LeRobotDataset("local/synthetic_motion", root=output)
    for key in (V_FRONT, A_FRONT, V_WRIST, "observation.motion.wrist.acceleration"):
        assert dataset.meta.features[key]["dtype"] == "float32" and dataset.meta.features[key]["shape"] == (392,)
        assert dataset.meta.stats[key]["mean"].shape == (392,) and dataset.meta.stats[key]["count"][0] == 3 * FRAMES
    columns = dataset.hf_dataset.with_format("numpy")[:FRAMES]  # episode 0, without decoding the videos
    velocity, acceleration = np.stack(columns[V_FRONT]), np.stack(columns[A_FRONT])  # (T, 392) px/s, px/s^2
    assert not velocity[0].any() and not acceleration[:2].any()  # episode start: unknown -> 0
    expected_v = [FPS * (front_shift(t) - front_shift(t - 1)) for t in range(1, FRAMES)]  # 37.5 ... 187.5 px/s
    # AV1 at crf 30 costs DIS up to ~0.3 px per frame on this texture, i.e. ~10 px/s
    np.testing.assert_allclose(np.median(interior(velocity[1:])[..., 0], axis=1), expected_v, rtol=0.1, atol=5.0)
    np.testing.assert_allclose(np.median(interior(velocity[1:])[..., 1], axis=1), 0.0, atol=5.0)
    assert abs(np.median(interior(acceleration[2:])[..., 0]) - 0.5 * FPS**2) < 90.0  # 450 px/s^2
    wrist = interior(np.stack(columns[V_WRIST])[1:])  # pixels of the 224x224 resize
    assert abs(np.median(wrist[..., 1]) - FPS * 224 / 160) < 3.0 and abs(np.median(wrist[..., 0])) < 3.0
    source = LeRobotDataset("local/synthetic", root=synthetic_source)
    for index in (0, 17, 35):  # the very frames of the source: videos copied, not re-encoded
        assert (dataset[index][WRIST] == source[index][WRIST]).all()
        assert dataset[index]["task"] == source[index]["task"]
    episodes = pd.read_parquet(output / "meta" / "episodes" / "chunk-000" / "file-000.parquet")
    assert episodes[f"stats/{V_FRONT}/mean"].map(len).tolist() == [392] * 3  # per-episode stats: split/delete keep them
    assert episodes["stats/episode_index/min"].map(lambda v: v[0]).tolist() == [0, 1, 2]  # re-indexed, then shifted
    metadata = json.loads((output / "meta" / "motion_features.json").read_text())
    assert metadata["estimator"] == {"name": "dis", "params": {"preset": "medium"}}
    assert metadata["units"]["velocity"] == "px/s" and metadata["skipped_episodes"] == []
    assert "**dis** (preset=medium)" in (output / "README.md").read_text()
    assert not (tmp_path / "out.staging").exists()  # removed after success


def test_stream_matches_batch():
    frames = translating_sequence(64, 96, [(0.7 * t, -0.4 * t * t) for t in range(9)])
    estimator = make_flow_estimator("dis")
    expected = episode_patch_motion(frames, estimator, fps=15)
    streamed = stream_patch_motion(iter(frames), estimator, fps=15, batch_size=3)
    for mine, reference in zip(streamed, expected, strict=True):
        np.testing.assert_array_equal(mine, reference)


def test_recorded_sim_dataset_in_two_workers_and_aggregation(tmp_path):
    source = tmp_path / "sim"
    env = DynConveyorEnvConfig(speed_cm_s=20.0, latency_ms=0.0, episode_length=12, ground_truth_flow=True)
    record(
        SimRecordConfig(
            env=env, dataset=SimDatasetConfig(repo_id="local/sim", root=str(source)), episodes=2, keep_failed=True
        )
    )
    cfg = EnrichMotionConfig(
        dataset=SourceDatasetConfig(repo_id="local/sim", root=str(source)),
        output=OutputDatasetConfig(root=str(tmp_path / "sim_motion")),
        episodes_per_shard=1,
        executor=ExecutorConfig(workers=2),
    )
    output = enrich_motion(cfg)
    dataset = LeRobotDataset("local/sim_motion", root=output)
    assert len(dataset) == 24 and dataset[5][V_FRONT].shape == (392,)
    columns = dataset.hf_dataset.with_format("numpy")[:]
    velocity, truth = np.stack(columns[V_FRONT]), np.stack(columns["privileged.patch_flow"]) * FPS  # px/s
    moving = np.abs(truth) > 10.0
    assert moving.sum() > 20 and np.corrcoef(truth[moving], velocity[moving])[0, 1] > 0.5  # same convention
    aggregate_datasets(["a", "b"], "local/twice", roots=[output, output], aggr_root=tmp_path / "twice")
    twice = LeRobotDataset("local/twice", root=tmp_path / "twice")
    assert len(twice) == 48 and twice.meta.stats[V_FRONT]["count"][0] == 48
    np.testing.assert_array_equal(twice[24 + 7][V_FRONT].numpy(), velocity[7])


def test_corrupt_video_fail_then_resume_with_skip(synthetic_source, tmp_path):
    import shutil

    source = tmp_path / "source"
    shutil.copytree(synthetic_source, source)
    broken = source / "videos" / FRONT / "chunk-000" / "file-001.mp4"  # episode 1's front camera
    broken.write_bytes(b"this is not a video" * 64)
    with pytest.raises(EpisodeDecodeError, match=r"episode 1 \(camera observation.images.front.*file-001.mp4") as err:
        enrich_motion(config(source, tmp_path, keep_staging=True))
    assert "--on_decode_error=skip" in str(err.value)
    assert not (tmp_path / "out").exists()  # never a half-written output
    layout = StagingLayout(tmp_path / "out.staging")
    assert layout.shard_done(0) and not layout.shard_done(1)
    finished = {kind: layout.part(0, kind).stat().st_mtime_ns for kind in ("frames", "stats", "report")}

    output = enrich_motion(config(source, tmp_path, keep_staging=True, on_decode_error="skip"))
    assert {kind: layout.part(0, kind).stat().st_mtime_ns for kind in finished} == finished  # not recomputed
    assert [s["episode_index"] for s in layout.read_report(1)["skipped"]] == [1]
    dataset = LeRobotDataset("local/synthetic_motion", root=output)
    assert dataset.meta.total_episodes == 2 and len(dataset) == 2 * FRAMES
    metadata = json.loads((output / "meta" / "motion_features.json").read_text())
    assert metadata["source_episode_index"] == [0, 2] and "file-001.mp4" in metadata["skipped_episodes"][0]["error"]
    reference = LeRobotDataset("local/synthetic", root=synthetic_source)
    assert (dataset[FRAMES + 3][FRONT] == reference[2 * FRAMES + 3][FRONT]).all()  # source episode 2
    assert dataset[FRAMES + 3]["episode_index"] == 1 and dataset[FRAMES + 3]["index"] == FRAMES + 3


def test_bad_inputs_name_the_problem_and_the_fix(synthetic_source, tmp_path):
    with pytest.raises(SourceDatasetNotFoundError, match=r"meta/info.json is missing.*--dataset.root"):
        enrich_motion(config(tmp_path / "nowhere", tmp_path))
    no_video = tmp_path / "no_video"
    features = {"observation.state": {"dtype": "float32", "shape": (2,), "names": None}}
    dataset = LeRobotDataset.create("local/no_video", fps=FPS, features=features, root=no_video, use_videos=False)
    dataset.add_frame({"observation.state": np.zeros(2, np.float32), "task": "idle"})
    dataset.save_episode()
    dataset.finalize()
    with pytest.raises(NoVideoFeaturesError, match=r"no video features.*observation.state"):
        enrich_motion(config(no_video, tmp_path))
    (tmp_path / "taken").mkdir()
    with pytest.raises(OutputExistsError, match=r"choose another --output\.root"):
        enrich_motion(
            EnrichMotionConfig(
                SourceDatasetConfig("x", str(synthetic_source)), OutputDatasetConfig(root=str(tmp_path / "taken"))
            )
        )
    with pytest.raises(ValueError, match="not an image flow estimator"):
        enrich_motion(config(synthetic_source, tmp_path, estimator="ground_truth"))


def test_staging_of_other_settings_is_refused(synthetic_source, tmp_path):
    from lerobot_ahead.datasets.motion_enrichment import prepare

    prepare(config(synthetic_source, tmp_path))
    with pytest.raises(StagingMismatchError, match=r"another settings.*delete"):
        prepare(config(synthetic_source, tmp_path, estimator="farneback"))


def test_video_file_groups_never_split_a_file():
    episodes = pd.DataFrame(
        {
            "videos/a/file": ["a0", "a0", "a1", "a1", "a2", "a2"],
            "videos/b/file": ["b0", "b0", "b0", "b1", "b2", "b3"],  # b0 spans a0 and a1
        }
    )
    assert video_file_groups(episodes, ["a", "b"]) == [(0, 4), (4, 6)]
    assert video_file_groups(episodes, ["a"]) == [(0, 2), (2, 4), (4, 6)]


def test_cli_flags(synthetic_source, tmp_path, monkeypatch):
    args = [
        "lerobot-ahead-enrich-motion",
        "--dataset.repo_id=local/synthetic",
        f"--dataset.root={synthetic_source}",
        f"--output.root={tmp_path / 'cli'}",
        "--estimator=frame_diff",
        "--estimator_params={blur_sigma: 2.0}",
        "--ego_motion=true",
        "--on_decode_error=skip",
        "--executor.workers=1",
    ]
    monkeypatch.setattr(sys, "argv", args)
    main()
    metadata = json.loads((tmp_path / "cli" / "meta" / "motion_features.json").read_text())
    assert metadata["estimator"] == {"name": "frame_diff", "params": {"blur_sigma": 2.0, "eps": 0.01}}
    assert metadata["ego_motion"]["enabled"] and metadata["ego_motion"]["params"]["grid_step"] == 8
    assert metadata["command"].startswith("lerobot-ahead-enrich-motion --dataset.repo_id=local/synthetic")


def test_slurm_executors_chain_the_stages(synthetic_source, tmp_path):
    from lerobot_ahead.datasets.motion_enrichment import prepare

    layout, plan = prepare(config(synthetic_source, tmp_path))
    executor = ExecutorConfig(type="slurm", partition="cpu", cpus_per_task=2)
    compute, assemble, merge = slurm_executors(executor, layout, plan, "skip", {})
    assert (compute.tasks, assemble.tasks, merge.tasks) == (len(plan.shards), len(plan.groups), 1)
    assert merge.depends is assemble and assemble.depends is compute
    assert Plan.load(layout).groups == [(0, 1), (1, 2), (2, 3)]  # one video file per episode
