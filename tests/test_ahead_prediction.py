"""benchmarks/ahead_prediction.py: AHEAD vs persistence vs flow-shift on a tiny token-cached dataset.

The dataset: 2 episodes x 16 frames at 30 fps, a fixed random background of 196 tokens (32 wide) and one
"object" token that moves one patch (16 px) to the right per frame along a row, with the motion features
a flow estimator would give (V = 480 px/s at the object's patch, A = 0; V = A = 0 at frame 0, A = 0 at
frame 1). The policy: an untrained tiny AHEAD around a tiny minivla (as in test_ahead.py).
"""

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_STATE
from test_ahead import ACCELERATION, TASK, TOKEN_DIM, VELOCITY, ahead_config, token_dataset_features

from lerobot_ahead.datasets.token_cache import OBS_VLA_TOKENS
from lerobot_ahead.policies.ahead.modeling_ahead import AheadPolicy
from lerobot_ahead.policies.ahead.processor_ahead import make_ahead_pre_post_processors

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import ahead_prediction as ap

FPS, FRAMES, EPISODES, ROWS = 30, 16, 2, 14
OBJECT_ROW = (3, 9)  # per episode
SPEED_PX_S = 16.0 * FPS  # one patch per frame


@pytest.fixture(scope="module")
def policy_path(backbone_path, tmp_path_factory) -> str:
    torch.manual_seed(0)
    config = ahead_config(backbone_path, tau_flow=100.0)
    path = tmp_path_factory.mktemp("ahead") / "policy"
    for part in (AheadPolicy(config), *make_ahead_pre_post_processors(config)):
        part.save_pretrained(path)
    return str(path)


def episode_arrays(episode: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tokens (T, 196, d), velocity and acceleration (T, 196, 2) of one synthetic episode."""
    rng = np.random.default_rng(episode)
    background = rng.standard_normal((196, TOKEN_DIM)).astype(np.float32)
    thing = (3.0 + rng.standard_normal(TOKEN_DIM)).astype(np.float32)
    tokens = np.repeat(background[None], FRAMES, 0)
    velocity = np.zeros((FRAMES, 196, 2), np.float32)
    acceleration = np.zeros((FRAMES, 196, 2), np.float32)
    for t in range(FRAMES):
        if t < ROWS:  # the object leaves the grid after column 13
            index = OBJECT_ROW[episode] * ROWS + t
            tokens[t, index] = thing
            if t >= 1:
                velocity[t, index] = (SPEED_PX_S, 0.0)
    return tokens, velocity, acceleration


@pytest.fixture(scope="module")
def dataset_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("data") / "tokens"
    features = token_dataset_features()
    dataset = LeRobotDataset.create("local/tiny_tokens", fps=FPS, features=features, root=root, use_videos=False)
    for episode in range(EPISODES):
        tokens, velocity, acceleration = episode_arrays(episode)
        for t in range(FRAMES):
            frame = {
                OBS_VLA_TOKENS: tokens[t].reshape(-1),
                VELOCITY: velocity[t].reshape(-1),
                ACCELERATION: acceleration[t].reshape(-1),
                OBS_STATE: np.zeros(12, np.float32),
                ACTION: np.zeros(5, np.float32),
            }
            dataset.add_frame({**frame, "task": TASK})
        dataset.save_episode()
    dataset.finalize()
    return root


# ----- the flow-shift baseline -----
def test_flow_shift_moves_each_token_by_its_own_displacement():
    dt, patch = 1 / 30, 16
    tokens = torch.randn(1, 196, 4)
    velocity, acceleration = torch.zeros(1, 196, 2), torch.zeros(1, 196, 2)
    source = 5 * 14 + 5
    velocity[0, source] = torch.tensor([480.0, -960.0])  # +1 patch in x (right), -2 in y (up) per frame
    for k, destination in ((1, 3 * 14 + 6), (2, 1 * 14 + 7)):
        out = ap.flow_shift(tokens, velocity, acceleration, k, dt, (14, 14), patch)
        assert torch.equal(out[0, destination], tokens[0, source])
        others = [i for i in range(196) if i != destination]
        assert torch.equal(out[0, others], tokens[0, others])  # incl. the source: nothing lands there
    # constant acceleration: A (k dt)^2 / 2 = 16 px at k = 1 and 64 px (4 patches) at k = 2
    velocity.zero_()
    acceleration[0, source] = torch.tensor([2 * 16 * 900.0, 0.0])
    assert torch.equal(
        ap.flow_shift(tokens, velocity, acceleration, 1, dt, (14, 14), patch)[0, source + 1], tokens[0, source]
    )
    assert torch.equal(
        ap.flow_shift(tokens, velocity, acceleration, 2, dt, (14, 14), patch)[0, source + 4], tokens[0, source]
    )
    # a displacement under half a patch leaves the grid as it is
    acceleration.zero_()
    velocity[0, source] = torch.tensor([7.0 * 30, 0.0])
    assert torch.equal(ap.flow_shift(tokens, velocity, acceleration, 1, dt, (14, 14), patch), tokens)


def test_flow_shift_collisions_and_leaving_the_grid():
    dt, patch = 1 / 30, 16
    tokens = torch.randn(2, 196, 4)
    velocity, acceleration = torch.zeros(2, 196, 2), torch.zeros(2, 196, 2)
    # sample 0: tokens 10 (+2 patches) and 11 (+1 patch) both land on 12; the larger displacement wins
    velocity[0, 10], velocity[0, 11] = torch.tensor([960.0, 0.0]), torch.tensor([480.0, 0.0])
    # sample 1: token 13 (last column) moves right, off the grid: dropped, its patch keeps v_t
    velocity[1, 13] = torch.tensor([480.0, 0.0])
    out = ap.flow_shift(tokens, velocity, acceleration, 1, dt, (14, 14), patch)
    assert torch.equal(out[0, 12], tokens[0, 10])
    assert torch.equal(out[0, [10, 11]], tokens[0, [10, 11]])
    assert torch.equal(out[1], tokens[1])


# ----- AHEAD's predictions -----
def test_one_rollout_equals_predict_with_a_fixed_horizon(policy_path):
    policy = AheadPolicy.from_pretrained(policy_path).eval()
    g = torch.Generator().manual_seed(3)
    tokens = torch.randn(2, 196, TOKEN_DIM, generator=g)
    velocity = torch.zeros(2, 196, 2)
    velocity[:, 40:50] = torch.tensor([200.0, 0.0])  # above tau_flow
    acceleration = torch.randn(2, 196, 2, generator=g)
    instruction = policy.backbone.encode_instruction([TASK] * 2)
    grids, selected = ap.ahead_predictions(
        policy.model, tokens, velocity, acceleration, instruction, 3, torch.Generator().manual_seed(11)
    )
    assert grids.shape == (2, 3, 196, TOKEN_DIM) and (selected.sum(1) >= 1).all()
    for k in (1, 2, 3):
        reference = policy.model.predict(
            tokens, velocity, acceleration, instruction, torch.Generator().manual_seed(11), fixed_horizon=k
        )
        assert torch.equal(grids[:, k - 1], reference.tokens)
        assert torch.equal(grids[:, k - 1][~selected], tokens[~selected])  # unselected tokens pass through


# ----- the benchmark end to end -----
def test_benchmark_writes_json_table_and_plot(policy_path, dataset_root, tmp_path, capsys):
    out = tmp_path / "ahead_prediction.json"
    argv = [f"--policy.path={policy_path}", "--dataset.repo_id=local/tiny_tokens", f"--dataset.root={dataset_root}"]
    argv += ["--episodes", "1", "0", "--k-max=3", "--frames-per-episode=4", "--seed=0", "--per-sample"]
    assert ap.main([*argv, f"--out={out}"]) == 0
    printed = capsys.readouterr().out
    assert "flow-shift" in printed and ("PASS:" in printed or "FAIL" in printed)
    result = json.loads(out.read_text())
    assert out.with_suffix(".png").stat().st_size > 0
    assert {"meta", "settings", "policy", "dataset", "episodes", "per_k", "criterion", "samples"} <= set(result)
    assert result["episodes"] == [1, 0] and result["dataset"]["repo_id"] == "local/tiny_tokens"
    assert result["settings"]["k_max"] == 3 and result["settings"]["dt_s"] == pytest.approx(1 / FPS)
    assert result["n_samples"] == 8 and [r["k"] for r in result["per_k"]] == [1, 2, 3]
    for record in result["per_k"]:
        for metric in ap.METRICS:
            entry = record[metric]
            assert set(ap.METHODS) <= set(entry) and 0.0 <= entry["ahead_beats_persistence"] <= 1.0
            assert all(entry[m]["n"] == entry["n"] == 8 for m in ap.METHODS)
            assert all(entry[m]["mean"] >= 0 and entry[m]["se"] >= 0 for m in ap.METHODS)
    crit = result["criterion"]
    assert crit["ks"] == [1, 2, 3] and crit["pass"] == (crit["failing_ks"] == [])
    # by phase: (t - 2) / 11 over the 11 eligible frames 2..12, so t = 2, 5, 9, 12 -> bins 0, 1, 3, 4 of 5
    assert [s["phase"] for s in result["samples"][:4]] == [0.0, round(3 / 11, 4), round(7 / 11, 4), round(10 / 11, 4)]
    assert [row["n"] for row in result["by_phase"]] == [2, 2, 0, 2, 2]
    first = result["by_phase"][0]["persistence_minus_ahead"][0]
    in_bin = [s for s in result["samples"] if s["phase"] < 0.2]
    expected = np.mean([e["persistence"][0] - e["ahead"][0] for e in (s["errors"]["selected"] for s in in_bin)])
    assert first["mean"] == pytest.approx(expected, rel=1e-9) and first["n"] == 2
    assert "by episode phase" in printed
    at_two = [s["errors"]["selected"] for s in result["samples"] if s["frame_index"] == 2]
    assert result["first_frame"]["n"] == 2 and "t = 2 (first frame with motion)" in printed
    expected = np.mean([e["persistence"][2] - e["ahead"][2] for e in at_two])
    assert result["first_frame"]["persistence_minus_ahead"][2]["mean"] == pytest.approx(expected, rel=1e-9)

    # frames: evenly spaced in [2, 16 - 1 - 3]; errors against the arrays the dataset was built from
    assert [s["frame_index"] for s in result["samples"]] == [2, 5, 9, 12] * 2
    for sample in result["samples"]:
        tokens, _, _ = episode_arrays(sample["episode"])
        t = sample["frame_index"]
        assert sample["selected_tokens"] >= 1 and sample["task"] == TASK
        for k in (1, 2, 3):
            persistence_full = float(((tokens[t].astype(np.float64) - tokens[t + k]) ** 2).mean())
            errors = sample["errors"]
            assert errors["full"]["persistence"][k - 1] == pytest.approx(persistence_full, rel=1e-12)
            # only the object's old patch and its new one (if still in view) change
            changed = 2 if t + k < ROWS else 1
            assert errors["changed"]["persistence"][k - 1] == pytest.approx(persistence_full * 196 / changed, rel=1e-9)
            # flow-shift: the object lands where it really is (if still in view) and leaves a ghost behind
            shifted = tokens[t].astype(np.float64)
            source = OBJECT_ROW[sample["episode"]] * ROWS + t
            if t + k < ROWS:
                shifted[source + k] = tokens[t, source]
            expected = float(((shifted - tokens[t + k]) ** 2).mean())
            assert errors["full"]["flow_shift"][k - 1] == pytest.approx(expected, rel=1e-9)
            if t + k < ROWS:
                assert errors["full"]["flow_shift"][k - 1] < errors["full"]["persistence"][k - 1]


def test_motion_scale_reaches_the_world_model_and_leaves_the_flow_shift_baseline(
    policy_path, dataset_root, tmp_path, monkeypatch
):
    given = []
    original = ap.ahead_predictions

    def recording(model, tokens, velocity, acceleration, *rest):
        given.append((velocity.clone(), acceleration.clone()))
        return original(model, tokens, velocity, acceleration, *rest)

    monkeypatch.setattr(ap, "ahead_predictions", recording)
    argv = [f"--policy.path={policy_path}", "--dataset.repo_id=local/tiny_tokens", f"--dataset.root={dataset_root}"]
    argv += ["--episodes", "0", "--k-max=2", "--frames-per-episode=3", "--seed=0", "--per-sample"]
    results = {}
    for scale in (1.0, 0.0):
        out = tmp_path / f"scale_{scale}.json"
        assert ap.main([*argv, f"--motion-scale={scale}", f"--out={out}"]) == 0
        results[scale] = json.loads(out.read_text())
    (v1, _), (v0, a0) = given
    assert v1.abs().sum() > 0 and torch.count_nonzero(v0) == 0 and torch.count_nonzero(a0) == 0
    assert results[0.0]["settings"]["motion_scale"] == 0.0 and results[1.0]["settings"]["motion_scale"] == 1.0
    for with_motion, blind in zip(results[1.0]["samples"], results[0.0]["samples"], strict=True):
        assert blind["errors"]["full"]["flow_shift"] == with_motion["errors"]["full"]["flow_shift"]
        assert blind["errors"]["full"]["persistence"] == with_motion["errors"]["full"]["persistence"]


def test_frames_per_episode_zero_takes_every_eligible_frame():
    assert ap.sample_frames(16, 3, 0) == list(range(2, 13))
    assert ap.sample_frames(16, 3, 4) == [2, 5, 9, 12]
    assert ap.sample_frames(5, 3, 0) == []


def test_a_strided_checkpoint_is_scored_against_frame_t_plus_k_times_stride(backbone_path, dataset_root, tmp_path):
    """rollout_stride=2: step k is compared with frame t + 2k and the flow shift moves 2k frames' worth."""
    torch.manual_seed(0)
    config = ahead_config(backbone_path, tau_flow=100.0)
    config.rollout_stride = 2
    path = tmp_path / "strided"
    for part in (AheadPolicy(config), *make_ahead_pre_post_processors(config)):
        part.save_pretrained(path)
    out = tmp_path / "strided.json"
    argv = [f"--policy.path={path}", "--dataset.repo_id=local/tiny_tokens", f"--dataset.root={dataset_root}"]
    argv += ["--episodes", "0", "--k-max=3", "--frames-per-episode=3", "--per-sample", f"--out={out}"]
    assert ap.main(argv) == 0
    result = json.loads(out.read_text())
    assert result["settings"]["rollout_stride"] == 2
    assert [s["frame_index"] for s in result["samples"]] == [2, 6, 9]  # t + 3 * 2 <= 15
    for sample in result["samples"]:
        tokens, _, _ = episode_arrays(0)
        t = sample["frame_index"]
        for k in (1, 2, 3):
            persistence_full = float(((tokens[t].astype(np.float64) - tokens[t + 2 * k]) ** 2).mean())
            assert sample["errors"]["full"]["persistence"][k - 1] == pytest.approx(persistence_full, rel=1e-12)
            if t + 2 * k < ROWS:  # the flow shift lands the object where it is 2k frames later
                assert sample["errors"]["full"]["flow_shift"][k - 1] < persistence_full


def test_bad_input_is_a_clear_error(policy_path, dataset_root, tmp_path, capsys):
    argv = [f"--policy.path={policy_path}", "--dataset.repo_id=local/tiny_tokens", f"--dataset.root={dataset_root}"]
    assert ap.main([*argv, "--episodes", "5", f"--out={tmp_path / 'x.json'}"]) == 2
    assert "the dataset has episodes 0..1" in capsys.readouterr().err
    assert ap.main([*argv, "--episodes", "0", "--k-max=14", f"--out={tmp_path / 'x.json'}"]) == 2
    assert "too short" in capsys.readouterr().err


# ----- shrinkage towards persistence (lerobot-ahead-calibrate --what=prediction_shrinkage) -----
def test_fitted_shrinkage_is_the_least_squares_blend_and_predict_splices_it(policy_path, dataset_root, tmp_path):
    """The fit writes K_max factors in [0, 1] into the checkpoint; on the fitted frames the shrunk error is at most
    persistence's and the raw prediction's at every k; the calibrated policy's grid at horizon k is
    ``v_t + alpha_k (raw - v_t)`` on the selected tokens (and the raw grid elsewhere); the fit reads only the
    training episodes (``dataset_episodes``, else the checkpoint's train_config.json)."""
    import shutil

    from lerobot_ahead.policies.ahead.calibration import CalibrateConfig, CalibrationError, calibrate

    calibrated = tmp_path / "policy"
    shutil.copytree(policy_path, calibrated)
    (calibrated / "train_config.json").write_text(json.dumps({"dataset": {"episodes": [1]}}))
    cfg = CalibrateConfig(
        what="prediction_shrinkage",
        policy_path=str(calibrated),
        dataset_repo_id="local/tiny_tokens",
        dataset_root=str(dataset_root),
        samples=6,
    )
    record = calibrate(cfg)
    assert record["episodes"] == [1] and record["fitted_frames"] == 4  # t = 2..5 of the 16 frames, k_max = 10
    alpha = json.loads((calibrated / "config.json").read_text())["prediction_shrinkage"]
    assert alpha == record["value"] and len(alpha) == 10 and all(0.0 <= a <= 1.0 for a in alpha)
    for persistence, raw, shrunk in zip(
        record["mse_persistence"], record["mse_prediction"], record["mse_shrunk"], strict=True
    ):
        assert shrunk <= min(persistence, raw) + 1e-9
    assert calibrate(CalibrateConfig(**{**cfg.__dict__, "dataset_episodes": [0, 1]}))["episodes"] == [0, 1]
    with pytest.raises(CalibrationError, match="episodes \\[7\\]"):
        calibrate(CalibrateConfig(**{**cfg.__dict__, "dataset_episodes": [7]}))

    raw_policy, shrunk_policy = AheadPolicy.from_pretrained(policy_path).eval(), AheadPolicy.from_pretrained(calibrated)
    alpha = shrunk_policy.config.prediction_shrinkage
    tokens, velocity, acceleration = (torch.from_numpy(a[2:4]) for a in episode_arrays(0))
    instruction = raw_policy.backbone.encode_instruction([TASK] * 2)
    for k in (1, 3):
        raw, shrunk = (
            p.model.predict(
                tokens, velocity, acceleration, instruction, torch.Generator().manual_seed(5), fixed_horizon=k
            )
            for p in (raw_policy, shrunk_policy.eval())
        )
        selected = torch.zeros(2, 196, dtype=torch.bool).scatter_(1, raw.selection.index, raw.selection.keep)
        expected = tokens + alpha[k - 1] * (raw.tokens - tokens)
        torch.testing.assert_close(shrunk.tokens[selected], expected[selected])
        assert torch.equal(shrunk.tokens[~selected], tokens[~selected])


def test_shrinkage_factors_must_cover_k_max_within_zero_and_one(backbone_path):
    from test_ahead import ahead_config

    with pytest.raises(ValueError, match="prediction_shrinkage"):
        ahead_config(backbone_path, prediction_shrinkage=[0.5, 0.5])
    with pytest.raises(ValueError, match="prediction_shrinkage"):
        ahead_config(backbone_path, prediction_shrinkage=[1.5] * 10)
    with pytest.raises(ValueError, match="fixed_horizon"):
        ahead_config(backbone_path, prediction_shrinkage=[0.5] * 10, fixed_horizon=12)
    assert ahead_config(backbone_path, prediction_shrinkage=[0.5] * 10).prediction_shrinkage == [0.5] * 10
