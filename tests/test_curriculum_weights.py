"""Stage 3's curriculum sampling weights (paper Appendix A, "Training Protocol", Phase 2): the Fréchet
maths, `lerobot-ahead-curriculum-weights` on a real merge of two tiny token caches, and the policy's
importance-weighted world-model loss.

The token caches are written directly (no video, no encoder): every frame's 196 patch tokens are a
chosen 32-d vector plus patch offsets that average to zero, so the pooled feature is known exactly.
"""

import json
import shutil
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
import torch
from lerobot.datasets.aggregate import aggregate_datasets
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from test_ahead import ahead_config, training_batch
from test_ahead_train_cli import SMALL, lerobot_train

from lerobot_ahead.datasets.curriculum_weights import (
    CurriculumWeightsConfig,
    DatasetRef,
    SourceConfig,
    compute_weights,
    main,
)
from lerobot_ahead.datasets.frechet import (
    GaussianAccumulator,
    Reference,
    fit_gaussian,
    frechet_distance,
    frechet_distance_to,
    rank_percentile_factors,
)
from lerobot_ahead.datasets.sampling_weights import (
    COLUMNS,
    SAMPLING_WEIGHTS_FILE,
    SamplingWeightsError,
    info_path,
    read_weights_table,
)
from lerobot_ahead.datasets.token_cache import (
    OBS_VLA_TOKENS,
    TOKEN_CACHE_INFO_FILE,
    TokenCacheInfo,
    backbone_fingerprint,
)
from lerobot_ahead.policies.ahead.modeling_ahead import AheadInputError, AheadPolicy, load_sampling_weights

N, D = 196, 32
VELOCITY, ACCELERATION = "observation.motion.front.velocity", "observation.motion.front.acceleration"
PAD = f"{OBS_VLA_TOKENS}_is_pad"
U = np.ones(D) / np.sqrt(D)  # the direction episodes are shifted along
LAB_MEAN = 8.0 * np.eye(D)[0]


# ----- Fréchet distance, Gaussians, mapping -----
def test_frechet_distance_against_the_closed_form():
    rng = np.random.default_rng(0)
    rotation, _ = np.linalg.qr(rng.standard_normal((D, D)))
    s1, s2 = rng.uniform(0.1, 3.0, D), rng.uniform(0.1, 3.0, D)
    mu1, mu2 = rng.standard_normal(D), rng.standard_normal(D)
    a = fit_gaussian(np.zeros((1, D)))  # a point mass: covariance 0 (rank 0)
    # commuting covariances R diag(s) R^T: d^2 = |mu1 - mu2|^2 + sum (sqrt(s1) - sqrt(s2))^2
    a = type(a)(mu1, rotation @ np.diag(s1) @ rotation.T, 10)
    b = type(a)(mu2, rotation @ np.diag(s2) @ rotation.T, 10)
    expected = np.sqrt(np.sum((mu1 - mu2) ** 2) + np.sum((np.sqrt(s1) - np.sqrt(s2)) ** 2))
    assert frechet_distance(a, b) == pytest.approx(expected, rel=1e-9)
    assert frechet_distance(b, a) == pytest.approx(expected, rel=1e-9)
    assert frechet_distance(a, a) == pytest.approx(0.0, abs=1e-6)
    point = type(a)(mu1, np.zeros((D, D)), 1)  # rank-deficient: d^2 = |mu1 - mu2|^2 + tr(S2)
    assert frechet_distance(point, b) == pytest.approx(np.sqrt(np.sum((mu1 - mu2) ** 2) + s2.sum()), rel=1e-9)


@pytest.mark.parametrize("length", [1, 5, D + 20])
def test_low_rank_distance_equals_the_dense_one(length):
    from scipy.linalg import sqrtm

    rng = np.random.default_rng(length)
    reference = fit_gaussian(rng.standard_normal((200, D)) @ rng.standard_normal((D, D)) / 4)
    frames = rng.standard_normal((length, D)) + 0.5
    fast = frechet_distance_to(frames, Reference.of(reference))
    assert fast == pytest.approx(frechet_distance(fit_gaussian(frames), reference), rel=1e-7)
    if length <= D:
        return  # scipy's sqrtm (FID's route) below is only reliable for full-rank covariances
    episode = fit_gaussian(frames)
    cross = sqrtm(episode.covariance @ reference.covariance).real
    squared = np.sum((episode.mean - reference.mean) ** 2) + np.trace(episode.covariance + reference.covariance)
    assert fast == pytest.approx(np.sqrt(squared - 2 * np.trace(cross)), rel=1e-5)


def test_streamed_gaussian_equals_the_batch_one_despite_an_offset():
    frames = np.random.default_rng(1).standard_normal((301, 4)) + 1e4
    accumulator = GaussianAccumulator(4)
    for chunk in np.array_split(frames, 7):
        accumulator.update(chunk)
    gaussian = accumulator.gaussian()
    assert gaussian.count == 301
    np.testing.assert_allclose(gaussian.mean, frames.mean(0), rtol=1e-12)
    np.testing.assert_allclose(gaussian.covariance, np.cov(frames.T), atol=1e-8)


def test_rank_percentile_factors():
    assert rank_percentile_factors(np.array([3.0, 1.0, 2.0, 2.0])).tolist() == [1.0, 5.0, 3.0, 3.0]  # ties share
    assert rank_percentile_factors(np.array([7.0])).tolist() == [5.0]
    assert rank_percentile_factors(np.array([0.5, 100.0, 0.6]), 2.0, 4.0).tolist() == [4.0, 2.0, 3.0]


# ----- the command on a merged dataset -----
def write_token_cache(root: Path, repo_id: str, episodes: list[np.ndarray], fingerprint: str, seed: int) -> Path:
    """A token-cache-like dataset: pooled frame features ``episodes[i] (L_i, D)``, motion, state, action.

    Tokens and motion are added with LeRobot's ``modify_features``, as ``lerobot-ahead-cache-tokens``
    does (``add_frame`` would compute per-dimension stats of 6272-wide rows: seconds per episode)."""
    from lerobot.datasets.dataset_tools import modify_features

    vector = {"dtype": "float32", "names": None}
    features = {"observation.state": {**vector, "shape": (12,)}, "action": {**vector, "shape": (5,)}}
    base = LeRobotDataset.create(repo_id, fps=30, root=root.with_name(f"{root.name}_base"), features=features)
    rng = np.random.default_rng(seed)
    for frames in episodes:
        for _ in frames:
            row = {key: rng.standard_normal(f["shape"]).astype(np.float32) for key, f in features.items()}
            base.add_frame({**row, "task": "pick up the red cup from the conveyor belt"})
        base.save_episode()
    base.finalize()
    offsets = rng.standard_normal((N, D))
    offsets -= offsets.mean(0)  # patches average to zero: the pooled feature is the frame's vector
    pooled = np.concatenate(episodes)
    tokens = (pooled[:, None, :] + offsets).reshape(len(pooled), N * D).astype(np.float32)
    velocity = np.zeros((len(pooled), N, 2), np.float32)
    velocity[:, 80:84] = 20.0  # a moving object, above tau_flow
    added = {
        OBS_VLA_TOKENS: (tokens, {**vector, "shape": (N * D,)}),
        VELOCITY: (velocity.reshape(len(pooled), -1), {**vector, "shape": (N * 2,)}),
        ACCELERATION: (np.zeros((len(pooled), N * 2), np.float32), {**vector, "shape": (N * 2,)}),
    }
    modify_features(LeRobotDataset(repo_id, root=base.root), add_features=added, output_dir=root, repo_id=repo_id)
    grid = (14, 14, 16, (224, 224))
    info = TokenCacheInfo(OBS_VLA_TOKENS, "minivla", "tiny", None, fingerprint, *grid, D, "front", repo_id, None)
    (root / TOKEN_CACHE_INFO_FILE).write_text(json.dumps(info.to_json()))
    return root


@pytest.fixture(scope="module")
def corpus(tmp_path_factory, backbone_path) -> SimpleNamespace:
    """Deployments sim ~ N(0, I) and lab ~ N(8 e_0, I/4); source A (egocentric): a0 from sim, a1, a2 far;
    source B (fixed camera): b0 from lab, b1, b2; merged A then B with LeRobot's aggregate_datasets."""
    base, rng = tmp_path_factory.mktemp("corpus"), np.random.default_rng(0)
    fingerprint = backbone_fingerprint(backbone_path)

    def normal(length, mean, scale=1.0):
        return mean + scale * rng.standard_normal((length, D))

    sim = write_token_cache(base / "sim", "local/sim", [normal(60, 0), normal(60, 0)], fingerprint, 1)
    lab = write_token_cache(base / "lab", "local/lab", [normal(80, LAB_MEAN, 0.5)], fingerprint, 2)
    a = [normal(40, 0), normal(25, 8 * U), normal(15, 40 * U)]
    b = [normal(40, LAB_MEAN, 0.5), normal(30, 12 * U), normal(12, 5 * U)]
    source_a = write_token_cache(base / "a", "local/a", a, fingerprint, 3)
    source_b = write_token_cache(base / "b", "local/b", b, fingerprint, 4)
    merged = base / "merged"
    aggregate_datasets(["local/a", "local/b"], "local/merged", roots=[source_a, source_b], aggr_root=merged)
    return SimpleNamespace(sim=sim, lab=lab, a=source_a, b=source_b, merged=merged, lengths=[40, 25, 15, 40, 30, 12])


def weights_config(corpus, **overrides) -> CurriculumWeightsConfig:
    sources = overrides.pop(
        "sources",
        [
            SourceConfig(repo_id="local/a", root=str(corpus.a), kind="egocentric"),
            SourceConfig(repo_id="local/b", root=str(corpus.b), kind="fixed_camera"),
        ],
    )
    deployments = overrides.pop(
        "deployments",
        [DatasetRef("local/sim", str(corpus.sim)), DatasetRef("local/lab", str(corpus.lab))],
    )
    return CurriculumWeightsConfig(
        dataset=DatasetRef("local/merged", str(corpus.merged)),
        sources=sources,
        deployments=deployments,
        rows_per_batch=7,  # batches that cut across episodes
        **overrides,
    )


@pytest.fixture(scope="module")
def weights(corpus) -> pd.DataFrame:
    path = compute_weights(weights_config(corpus), command="test")
    assert path == corpus.merged / SAMPLING_WEIGHTS_FILE
    return read_weights_table(path)


def test_feature_factor_5_near_deployment_1_far(weights):
    assert list(weights.columns) == list(COLUMNS)
    factor = dict(zip(["a0", "a1", "a2", "b0", "b1", "b2"], weights["feature_factor"], strict=True))
    assert factor["a0"] >= 4.2 and factor["b0"] >= 4.2  # drawn from a deployment: the two closest of six
    assert factor["a2"] == 1.0  # 40 sigma away from both
    assert weights["nearest_deployment"].tolist()[:1] + weights["nearest_deployment"].tolist()[3:4] == [
        "local/sim",
        "local/lab",
    ]
    order = np.argsort(weights["frechet_distance"].to_numpy())
    assert np.all(np.diff(weights["feature_factor"].to_numpy()[order]) < 0)  # closer -> larger


def test_source_factors_and_weight_is_the_product(weights, corpus):
    assert weights["source"].tolist() == ["local/a"] * 3 + ["local/b"] * 3
    assert weights["kind"].tolist() == ["egocentric"] * 3 + ["fixed_camera"] * 3
    assert weights["source_factor"].tolist() == [1.0] * 3 + [3.0] * 3
    np.testing.assert_allclose(weights["weight"], weights["feature_factor"] * weights["source_factor"])
    assert weights["length"].tolist() == corpus.lengths and weights["episode_index"].tolist() == list(range(6))


def test_sidecar_records_the_run(weights, corpus, backbone_path):
    sidecar = json.loads(info_path(corpus.merged / SAMPLING_WEIGHTS_FILE).read_text())
    assert sidecar["command"] == "test" and sidecar["deployment_frames"] == [120, 80]
    settings = sidecar["settings"]
    assert settings["fingerprint"] == backbone_fingerprint(backbone_path)
    assert [d["repo_id"] for d in settings["deployments"]] == ["local/sim", "local/lab"]
    assert settings["mapping"]["feature_factor_range"] == [1.0, 5.0] and "rank" in settings["mapping"]["feature_factor"]
    share = sidecar["summary"]["sources"]
    assert share["local/b"]["share_weighted_episodes"] > share["local/b"]["share_uniform_frames"]
    assert 0 < sidecar["summary"]["effective_batch_fraction"]["normalize_length"] <= 1
    assert not list((corpus.merged / "meta").glob(".*tmp*"))  # no temporary file left


def test_rerun_skips_other_settings_refused_overwrite_recomputes(corpus, tmp_path, monkeypatch):
    out = tmp_path / "w.parquet"
    cli = ["lerobot-ahead-curriculum-weights", "--dataset.repo_id=local/merged", f"--dataset.root={corpus.merged}"]
    cli += [
        f"--sources=[{{repo_id: local/a, root: {corpus.a}, kind: egocentric}}, "
        f"{{repo_id: local/b, root: {corpus.b}, kind: fixed_camera}}]",
        f"--deployments=[{{repo_id: local/sim, root: {corpus.sim}}}, {{repo_id: local/lab, root: {corpus.lab}}}]",
        f"--output_path={out}",
    ]
    monkeypatch.setattr(sys, "argv", cli)
    main()
    first = out.stat().st_mtime_ns
    assert "lerobot-ahead-curriculum-weights --dataset.repo_id" in json.loads(info_path(out).read_text())["command"]

    def never(*args, **kwargs):
        raise AssertionError("recomputed")

    monkeypatch.setattr("lerobot_ahead.datasets.curriculum_weights.episode_distances", never)
    main()  # same settings: nothing to do
    assert out.stat().st_mtime_ns == first
    monkeypatch.setattr(sys, "argv", [*cli, "--fixed_camera_factor=2"])
    with pytest.raises(SystemExit, match=r"other settings .*--overwrite=true"):
        main()
    monkeypatch.undo()
    path = compute_weights(weights_config(corpus, fixed_camera_factor=2.0, output_path=str(out), overwrite=True))
    assert read_weights_table(path)["source_factor"].tolist() == [1.0] * 3 + [2.0] * 3


def test_fingerprint_mismatch_is_refused(corpus, tmp_path):
    other = shutil.copytree(corpus.lab, tmp_path / "lab_other")
    sidecar = json.loads((other / TOKEN_CACHE_INFO_FILE).read_text())
    sidecar["backbone"]["fingerprint"] = "0123456789abcdef"
    (other / TOKEN_CACHE_INFO_FILE).write_text(json.dumps(sidecar))
    cfg = weights_config(corpus, deployments=[DatasetRef("local/sim", str(corpus.sim)), DatasetRef("x", str(other))])
    with pytest.raises(SamplingWeightsError, match=r"different backbones.*deployment x: 0123456789abcdef"):
        compute_weights(cfg)


def test_episode_count_or_order_mismatch_is_refused(corpus, monkeypatch):
    counted = [SourceConfig(kind="egocentric", episodes=3, name="a"), SourceConfig(kind="fixed_camera", episodes=2)]
    with pytest.raises(SamplingWeightsError, match=r"hold 5 episodes .* has 6"):
        compute_weights(weights_config(corpus, sources=counted))
    swapped = [
        SourceConfig(repo_id="local/b", root=str(corpus.b), kind="fixed_camera"),
        SourceConfig(repo_id="local/a", root=str(corpus.a), kind="egocentric"),
    ]
    with pytest.raises(SamplingWeightsError, match="in the order they were merged"):
        compute_weights(weights_config(corpus, sources=swapped))
    cli = ["x", "--dataset.repo_id=local/merged", f"--dataset.root={corpus.merged}"]
    cli += ["--sources=[{kind: egocentric, episodes: 4}]", f"--deployments=[{{repo_id: s, root: {corpus.sim}}}]"]
    monkeypatch.setattr(sys, "argv", cli)
    with pytest.raises(SystemExit, match="lerobot-ahead-curriculum-weights: SamplingWeightsError: the sources hold 4"):
        main()
    with pytest.raises(ValueError, match="kind='ego'"):
        weights_config(corpus, sources=[SourceConfig(kind="ego", episodes=1)])


# ----- the policy -----
def write_table(path: Path, weight: list[float], length: list[int]) -> Path:
    n = len(weight)
    table = pd.DataFrame(
        {
            "episode_index": np.arange(n),
            "source": ["s"] * n,
            "kind": ["fixed_camera"] * n,
            "length": length,
            "frechet_distance": np.zeros(n),
            "nearest_deployment": ["d"] * n,
            "feature_factor": weight,
            "source_factor": np.ones(n),
            "weight": weight,
        }
    )
    table.to_parquet(path, index=False)
    return path


def test_forward_weights_the_loss_as_the_weighted_mean_of_per_sample_losses(backbone_path, tmp_path):
    weight, length = [1.0, 3.0, 15.0], [10, 10, 20]
    table = write_table(tmp_path / "w.parquet", weight, length)
    torch.manual_seed(0)
    policy = AheadPolicy(ahead_config(backbone_path, sampling_weights_path=str(table)))
    batch = training_batch(b=3, seed=4)
    batch[PAD] = torch.zeros_like(batch[PAD])  # no padding: each sample's own loss is well defined
    batch["episode_index"] = torch.tensor([2, 0, 1])
    tokens, velocity, acceleration, valid = policy._training_tensors(batch)
    instruction = policy.instruction(batch)

    def losses(sample_weight):
        torch.manual_seed(0)  # the same noise, flow times and picked frames for every call
        return policy.model.world_model_losses(tokens, velocity, acceleration, valid, instruction, sample_weight)

    per_sample = torch.stack([losses(torch.eye(3)[j])["loss"] for j in range(3)])  # (B,) each sample alone
    torch.manual_seed(0)
    loss, _ = policy.forward(batch)
    r = torch.tensor([15.0 / 20, 1.0 / 10, 3.0 / 10])  # weight / length of episodes 2, 0, 1
    assert torch.allclose(loss, (r * per_sample).sum() / r.sum(), rtol=1e-5)
    unweighted = losses(None)
    assert torch.allclose(unweighted["loss"], per_sample.mean(), rtol=1e-5)
    assert not torch.allclose(loss, unweighted["loss"], rtol=1e-3)
    assert torch.allclose(losses(torch.full((3,), 7.0))["loss"], unweighted["loss"], rtol=1e-5)  # scale-free
    policy.config.sampling_weights_normalize_length = False
    policy.sampling_weights = None  # reload with the other setting
    torch.manual_seed(0)
    loss, _ = policy.forward(batch)
    r = torch.tensor([15.0, 1.0, 3.0])
    assert torch.allclose(loss, (r * per_sample).sum() / r.sum(), rtol=1e-5)


def test_missing_or_foreign_weights_name_the_command(backbone_path, tmp_path):
    config = ahead_config(backbone_path, sampling_weights_path="meta/lerobot_ahead_sampling_weights.parquet")
    meta = SimpleNamespace(root=tmp_path, episodes={"length": [10, 10]})
    with pytest.raises(SamplingWeightsError, match="lerobot-ahead-curriculum-weights"):
        load_sampling_weights(config, meta)  # no file
    (tmp_path / "meta").mkdir()
    write_table(tmp_path / SAMPLING_WEIGHTS_FILE, [1.0, 2.0, 3.0], [10, 10, 10])
    with pytest.raises(SamplingWeightsError, match=r"has 2 episodes.*lerobot-ahead-curriculum-weights"):
        load_sampling_weights(config, meta)  # another dataset's weights
    assert len(load_sampling_weights(config, SimpleNamespace(root=tmp_path, episodes={"length": [10] * 3}))) == 3
    policy = AheadPolicy(config)  # no dataset metadata: a relative path cannot be resolved
    with pytest.raises(SamplingWeightsError, match="absolute path"):
        policy.forward({**training_batch(), "episode_index": torch.tensor([0, 1, 2])})
    policy = AheadPolicy(ahead_config(backbone_path, sampling_weights_path=str(tmp_path / SAMPLING_WEIGHTS_FILE)))
    with pytest.raises(AheadInputError, match="episode_index"):
        policy.forward(training_batch())
    with pytest.raises(SamplingWeightsError, match=r"episode 5 .* cover episodes 0\.\.2"):
        policy.forward({**training_batch(), "episode_index": torch.tensor([0, 5, 2])})


def test_configs_parse(monkeypatch):
    from lerobot.configs import parser
    from lerobot.configs.train import TrainPipelineConfig

    configs = Path(__file__).resolve().parents[1] / "configs" / "ahead"
    monkeypatch.setattr(sys, "argv", ["x", f"--config_path={configs / 'curriculum_weights_stage3.yaml'}"])

    @parser.wrap()
    def weights(cfg: CurriculumWeightsConfig) -> CurriculumWeightsConfig:
        return cfg

    cfg = weights()
    assert [s.kind for s in cfg.sources] == ["egocentric"] * 2 + ["fixed_camera"] * 4 and len(cfg.deployments) == 2
    monkeypatch.setattr(sys, "argv", ["lerobot-train", f"--config_path={configs / 'pretrain_stage3.yaml'}"])

    @parser.wrap()
    def train(cfg: TrainPipelineConfig) -> TrainPipelineConfig:
        return cfg

    assert train().policy.sampling_weights_path == SAMPLING_WEIGHTS_FILE


@pytest.mark.slow
def test_lerobot_train_uses_the_stored_weights(corpus, weights, backbone_path, tmp_path):
    result = lerobot_train(
        [
            "--policy.type=ahead",
            f"--policy.backbone_path={backbone_path}",
            "--policy.device=cpu",
            "--policy.push_to_hub=false",
            f"--policy.sampling_weights_path={SAMPLING_WEIGHTS_FILE}",
            *SMALL,
            "--dataset.repo_id=local/merged",
            f"--dataset.root={corpus.merged}",
            "--batch_size=4",
            "--num_workers=0",
            "--steps=2",
            "--save_freq=2",
            "--log_freq=1",
            "--wandb.enable=false",
            f"--output_dir={tmp_path / 'train'}",
        ]
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "AHEAD: sampling weights of 6 episodes" in result.stdout + result.stderr
    assert (tmp_path / "train" / "checkpoints" / "last" / "pretrained_model" / "model.safetensors").is_file()
