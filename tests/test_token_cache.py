"""`lerobot-ahead-cache-tokens`: the one-time patch-token encoding (paper Appendix A, "Training Protocol", Phase 1).

The source is tiny (2 episodes x 5 frames, a 224x224 front camera and a 64x64 wrist camera as video,
state, action, a motion and a privileged column); the backbone a 1-layer minivla with 16-wide tokens.
"""

import hashlib
import json
import shutil
import sys

import numpy as np
import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_ahead.backbones import BackboneError
from lerobot_ahead.backbones.minivla_adapter import MiniVLABackbone
from lerobot_ahead.datasets import token_cache
from lerobot_ahead.datasets.token_cache import (
    OBS_VLA_TOKENS,
    BackboneConfig,
    CacheTokensConfig,
    OutputDatasetConfig,
    SourceDatasetConfig,
    TokenCacheError,
    TokenCacheMismatchError,
    backbone_fingerprint,
    cache_tokens,
    read_token_cache_info,
    write_token_dataset,
)
from lerobot_ahead.policies.minivla.configuration_minivla import MiniVLAConfig
from lerobot_ahead.policies.minivla.modeling_minivla import MiniVLAPolicy

FRONT, WRIST = "observation.images.front", "observation.images.wrist"
MOTION, PRIVILEGED = "observation.motion.front.velocity", "privileged.object_pose"
KEPT = (OBS_STATE, ACTION, MOTION, PRIVILEGED)
EPISODES, FRAMES, DIM = 2, 5, 16


def save_minivla(root, seed):
    torch.manual_seed(seed)
    config = MiniVLAConfig(
        dim_model=DIM,
        n_heads=2,
        dim_feedforward=32,
        n_encoder_layers=1,
        n_decoder_layers=1,
        device="cpu",
        push_to_hub=False,
        input_features={
            FRONT: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 224, 224)),
            OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(4,)),
        },
        output_features={ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(3,))},
    )
    MiniVLAPolicy(config).save_pretrained(root)
    return root


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    return save_minivla(tmp_path_factory.mktemp("ckpt") / "minivla", seed=0)


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    root = tmp_path_factory.mktemp("source") / "source"
    video = {"dtype": "video", "names": ["height", "width", "channels"]}
    vector = {"dtype": "float32", "names": None}
    features = {
        FRONT: {**video, "shape": (224, 224, 3)},
        WRIST: {**video, "shape": (64, 64, 3)},
        OBS_STATE: {**vector, "shape": (4,)},
        ACTION: {**vector, "shape": (3,)},
        MOTION: {**vector, "shape": (392,)},
        PRIVILEGED: {**vector, "shape": (7,)},
    }
    dataset = LeRobotDataset.create("local/tiny", fps=10, features=features, root=root)
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[0:224, 0:224]
    for episode in range(EPISODES):
        for t in range(FRAMES):  # a smooth moving pattern: AV1 keeps it recognisable
            phase = 0.3 * t + episode
            front = np.stack([np.sin(xx / 17 + phase), np.cos(yy / 23 - phase), np.sin((xx + yy) / 31)], -1)
            frame = {
                FRONT: ((front + 1) * 127).astype(np.uint8),
                WRIST: rng.integers(0, 255, (64, 64, 3), dtype=np.uint8),
                **{
                    key: rng.standard_normal(f["shape"]).astype(np.float32)
                    for key, f in features.items()
                    if key in KEPT
                },
            }
            dataset.add_frame({**frame, "task": f"task {episode}"})
        dataset.save_episode()
    dataset.finalize()
    motion_metadata = {"estimator": {"name": "dis", "params": {"preset": "fast"}}}  # as enrich-motion writes it
    (root / "meta" / "motion_features.json").write_text(json.dumps(motion_metadata))
    return root


def config(source, checkpoint, output, **overrides):
    backbone = overrides.pop("backbone", BackboneConfig(path=str(checkpoint)))
    return CacheTokensConfig(
        dataset=SourceDatasetConfig(repo_id="local/tiny", root=str(source)),
        output=OutputDatasetConfig(root=str(output)),
        backbone=backbone,
        batch_size=3,  # batches across the 5 frames of an episode: 3 + 2
        **overrides,
    )


@pytest.fixture(scope="module")
def cached(source, checkpoint, tmp_path_factory):
    return cache_tokens(config(source, checkpoint, tmp_path_factory.mktemp("out") / "tokens"))


def test_tokens_equal_the_backbone_on_the_decoded_frames(source, checkpoint, cached):
    backbone = MiniVLABackbone.from_pretrained(str(checkpoint))
    original = LeRobotDataset("local/tiny", root=source)
    dataset = LeRobotDataset("local/tiny_tokens", root=cached)
    assert dataset.meta.features[OBS_VLA_TOKENS]["shape"] == (196 * DIM,)
    for index in (0, 4, 6, 9):  # first and last frame of both episodes (separate batches)
        item = dataset[index]
        assert item[OBS_VLA_TOKENS].dtype == torch.float32 and item[OBS_VLA_TOKENS].shape == (196 * DIM,)
        expected = backbone.encode_patches(backbone.preprocess_images(original[index][FRONT][None]))  # (1, 196, d)
        torch.testing.assert_close(item[OBS_VLA_TOKENS].reshape(196, DIM), expected[0], rtol=1e-5, atol=1e-5)
    tokens = np.stack(dataset.hf_dataset.with_format("numpy")[:][OBS_VLA_TOKENS])
    assert len(np.unique(tokens.round(4), axis=0)) == EPISODES * FRAMES  # every frame its own tokens


def test_videos_dropped_other_columns_kept(source, cached):
    original = LeRobotDataset("local/tiny", root=source)
    dataset = LeRobotDataset("local/tiny_tokens", root=cached)
    assert dataset.meta.video_keys == [] and not (cached / "videos").exists()
    assert FRONT not in dataset[0] and WRIST not in dataset[0]
    assert dataset.meta.total_episodes == EPISODES and len(dataset) == EPISODES * FRAMES
    mine, theirs = dataset.hf_dataset.with_format("numpy")[:], original.hf_dataset.with_format("numpy")[:]
    for key in (*KEPT, "episode_index", "frame_index", "index", "timestamp", "task_index"):
        np.testing.assert_array_equal(np.stack(mine[key]), np.stack(theirs[key]), err_msg=key)
    assert [dataset[i]["task"] for i in (0, 7)] == ["task 0", "task 1"]
    assert not cached.with_name("tokens.staging").exists()


def test_stats_of_the_tokens(source, cached):
    dataset = LeRobotDataset("local/tiny_tokens", root=cached)
    stats = dataset.meta.stats[OBS_VLA_TOKENS]
    assert {"mean", "std", "min", "max", "count", "q01", "q10", "q50", "q90", "q99"} <= set(stats)
    tokens = np.stack(dataset.hf_dataset.with_format("numpy")[:][OBS_VLA_TOKENS]).astype(np.float64)
    assert stats["count"][0] == EPISODES * FRAMES and stats["mean"].shape == (196 * DIM,)
    np.testing.assert_allclose(stats["mean"], tokens.mean(0), atol=1e-5)
    np.testing.assert_allclose(stats["std"], tokens.std(0), atol=1e-5)
    np.testing.assert_allclose(stats["min"], tokens.min(0), atol=1e-6)
    np.testing.assert_allclose(stats["max"], tokens.max(0), atol=1e-6)
    assert (stats["q01"] <= stats["q50"]).all() and (stats["q50"] <= stats["q99"]).all()
    original = LeRobotDataset("local/tiny", root=source).meta.stats
    for key in KEPT:
        np.testing.assert_array_equal(dataset.meta.stats[key]["mean"], original[key]["mean"])
    assert FRONT not in dataset.meta.stats


def test_sidecar(source, checkpoint, cached):
    info = read_token_cache_info(cached)
    digest = hashlib.sha256((checkpoint / "model.safetensors").read_bytes()).hexdigest()[:16]
    assert info.fingerprint == backbone_fingerprint(checkpoint) == digest
    assert (info.adapter, info.backbone_path, info.backbone_revision) == ("minivla", str(checkpoint), None)
    assert (info.grid_rows, info.grid_cols, info.patch_size, info.image_size) == (14, 14, 16, (224, 224))
    assert info.token_dim == DIM and info.token_shape == (196, DIM) and info.feature_key == OBS_VLA_TOKENS
    assert (info.camera, info.source_repo_id, info.source_root) == (FRONT, "local/tiny", str(source.resolve()))
    assert info.extra["frames"] == EPISODES * FRAMES and sorted(info.extra["videos_dropped"]) == [FRONT, WRIST]
    info.check_fingerprint(digest)
    with pytest.raises(TokenCacheMismatchError, match=rf"fingerprint {digest}.*lerobot-ahead-cache-tokens"):
        info.check_fingerprint("0123456789abcdef")
    assert read_token_cache_info(source) is None
    kept = cached / "meta" / "motion_features.json"  # which estimator made the motion: kept for training's check
    assert kept.read_text() == (source / "meta" / "motion_features.json").read_text()


def test_rerun_skips_other_backbone_refused_overwrite_rebuilds(source, checkpoint, cached, tmp_path):
    sidecar = cached / "meta" / "lerobot_ahead_token_cache.json"
    before = sidecar.stat().st_mtime_ns
    assert cache_tokens(config(source, checkpoint, cached)) == cached
    assert sidecar.stat().st_mtime_ns == before  # skipped

    output = tmp_path / "copy"
    shutil.copytree(cached, output)
    other = save_minivla(tmp_path / "other", seed=1)
    with pytest.raises(TokenCacheMismatchError, match=r"backbone fingerprint .*--overwrite=true.*--output.root"):
        cache_tokens(config(source, other, output))
    cache_tokens(config(source, other, output, overwrite=True, drop_videos=False))
    assert read_token_cache_info(output).fingerprint == backbone_fingerprint(other)
    rebuilt = LeRobotDataset("local/tiny_tokens", root=output)
    assert sorted(rebuilt.meta.video_keys) == [FRONT, WRIST] and rebuilt[3][FRONT].shape == (3, 224, 224)
    first = LeRobotDataset("local/tiny_tokens", root=cached)[3][OBS_VLA_TOKENS]
    assert not torch.allclose(rebuilt[3][OBS_VLA_TOKENS], first)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy", "other"]  # no staging, no replaced copy left


def test_failure_leaves_no_output(source, checkpoint, tmp_path, monkeypatch):
    calls, original = [], token_cache.encode_frames

    def failing(*args):
        calls.append(1)
        if len(calls) > 1:
            raise RuntimeError("encoder crashed")
        return original(*args)

    monkeypatch.setattr(token_cache, "encode_frames", failing)
    with pytest.raises(RuntimeError, match="encoder crashed"):
        cache_tokens(config(source, checkpoint, tmp_path / "out"))
    assert list(tmp_path.iterdir()) == []


def test_bad_inputs_name_the_problem_and_the_fix(source, checkpoint, tmp_path, monkeypatch, capsys):
    out = tmp_path / "out"
    with pytest.raises(TokenCacheError, match=r"meta/info.json is missing.*--dataset.root"):
        cache_tokens(config(tmp_path / "nowhere", checkpoint, out))
    with pytest.raises(TokenCacheError, match=rf"--camera=observation.images.top.*\['{FRONT}', '{WRIST}'\]"):
        cache_tokens(config(source, checkpoint, out, camera="observation.images.top"))
    with pytest.raises(TokenCacheError, match=r"64x64 but backbone .* encodes 224x224"):
        cache_tokens(config(source, checkpoint, out, camera=WRIST))
    with pytest.raises(TokenCacheError, match=r"adapter='openvla'.*\['minivla', 'minivla_stem'\]"):
        cache_tokens(config(source, checkpoint, out, backbone=BackboneConfig(path=str(checkpoint), adapter="openvla")))
    with pytest.raises(BackboneError, match="Could not load"):
        cache_tokens(config(source, checkpoint, out, backbone=BackboneConfig(path=str(tmp_path / "no_ckpt"))))
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "notes.txt").write_text("mine")
    with pytest.raises(TokenCacheError, match="is no token cache"):
        cache_tokens(config(source, checkpoint, tmp_path / "taken", overwrite=True))
    assert not out.exists()

    argv = ["lerobot-ahead-cache-tokens", "--dataset.repo_id=local/tiny", f"--dataset.root={source}"]
    argv += [f"--backbone.path={checkpoint}", f"--output.root={out}", "--camera=observation.images.top"]
    monkeypatch.setattr(sys, "argv", argv)
    with pytest.raises(SystemExit) as exit_info:
        token_cache.main()
    assert "TokenCacheError: --camera=observation.images.top is not a feature" in str(exit_info.value.code)
    assert not out.exists()


def test_sidecar_file_is_plain_json(cached):
    data = json.loads((cached / "meta" / "lerobot_ahead_token_cache.json").read_text())
    assert data["backbone"]["adapter"] == "minivla" and data["grid"]["image_size"] == [224, 224]
    assert data["feature_key"] == OBS_VLA_TOKENS and data["camera"] == FRONT


def test_streamed_writer_keeps_row_order_across_batches_and_videos_when_asked(source, tmp_path):
    original = LeRobotDataset("local/tiny", root=source)
    rows = EPISODES * FRAMES
    tokens = np.arange(rows * 6, dtype=np.float32).reshape(rows, 6)  # row r holds 6r..6r+5
    info = {"dtype": "float32", "shape": (6,), "names": None}
    write_token_dataset(original, tokens, info, [WRIST], tmp_path / "out", "local/streamed", rows_per_batch=3)
    dataset = LeRobotDataset("local/streamed", root=tmp_path / "out")
    assert dataset.meta.video_keys == [FRONT] and WRIST not in dataset.meta.features
    column = np.stack(dataset.hf_dataset.with_format("numpy")[:][OBS_VLA_TOKENS])
    np.testing.assert_array_equal(column, tokens)  # batches of 3 over episodes of 5 frames
    item = dataset[6]
    assert item[FRONT].shape == (3, 224, 224) and item[OBS_VLA_TOKENS][0] == 36
    torch.testing.assert_close(item[FRONT], original[6][FRONT])
    with pytest.raises(TokenCacheError, match="the data files hold 10 frames, 9 were encoded"):
        write_token_dataset(original, tokens[:9], info, [WRIST], tmp_path / "short", "local/short")
