"""benchmarks/ahead_autoencoding_ceiling.py on the tiny token-cached dataset of test_ahead_prediction.py."""

import argparse
import json
import sys
from pathlib import Path

import numpy as np
from test_ahead_prediction import dataset_root, policy_path  # noqa: F401  (module fixtures)

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import ahead_autoencoding_ceiling as aec


def cli(policy: str, root: Path, out: Path) -> list[str]:
    return ["--policy.path", policy, "--dataset.repo_id", "local/tiny_tokens", "--dataset.root", str(root),
            "--out", str(out)]  # fmt: skip


def test_ceiling_is_measured_trained_and_written(policy_path, dataset_root, tmp_path):  # noqa: F811
    out = tmp_path / "ceiling.json"
    argv = [*cli(policy_path, dataset_root, out), "--held-out", "1", "--k-max", "4", "--eval-pairs", "16"]
    assert aec.main([*argv, "--steps", "30", "--eval-every", "15", "--batch-size", "8", "--lr", "3e-3"]) == 0
    result = json.loads(out.read_text())
    curve = result["curve"]
    assert [r["step"] for r in curve] == [0, 15, 30] and result["training_episodes"] == 1
    for r in curve:  # the moving object is selected, so both errors are over real tokens
        assert r["tokens"] > 0 and r["persistence"] > 0
        assert abs(r["ratio"] - r["autoencoding"] / r["persistence"]) < 1e-9
    assert Path(policy_path, "model.safetensors").is_file()  # the checkpoint on disk is read, never written
    saved = tmp_path / "wider"
    wider = ["--reinit", "latent_dim=32", "decoder_hidden=48", "--steps", "2", "--eval-every", "2"]
    assert aec.main([*argv, *wider, "--save", str(saved)]) == 0
    result = json.loads(out.read_text())
    assert result["reinit"] == ["latent_dim=32", "decoder_hidden=48"] and result["saved_to"] == str(saved)
    assert (result["config"]["latent_dim"], result["config"]["decoder_hidden"]) == (32, 48)
    reloaded = aec.load_policy(str(saved), "cpu")  # a checkpoint with the trained encoder and decoder
    assert (reloaded.config.latent_dim, reloaded.model.encoder.to_latent.out_features) == (32, 32)
    assert aec.main([*argv, "--save", str(saved)]) == 2  # never overwritten


def test_training_the_autoencoder_lowers_its_error_where_it_trains(policy_path, dataset_root):  # noqa: F811
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    policy = aec.load_policy(policy_path, "cpu")
    sampler = aec.PairSampler(policy, LeRobotDataset("local/tiny_tokens", root=dataset_root), k_max=4)
    rng = np.random.default_rng(0)
    batches = [sampler.fetch(sampler.draw([0], 32, rng))]
    before = aec.held_out_error(policy.model, batches, sampler.keys)
    args = argparse.Namespace(steps=40, batch_size=8, lr=3e-3, eval_every=40)
    aec.train_autoencoder(policy.model, sampler, [0], args, rng)
    after = aec.held_out_error(policy.model, batches, sampler.keys)
    assert after["persistence"] == before["persistence"]  # the same tokens, the same baseline
    assert after["autoencoding"] < 0.5 * before["autoencoding"]


def test_bad_inputs_name_the_flag(policy_path, dataset_root, tmp_path, capsys):  # noqa: F811
    base = cli(policy_path, dataset_root, tmp_path / "x.json")
    assert aec.main([*base, "--held-out", "1", "--k-max", "20"]) == 2
    assert "--k-max" in capsys.readouterr().err
    assert aec.main([*base, "--held-out", "1", "--reinit", "no_such_field=3"]) == 2
    assert "--reinit no_such_field=3" in capsys.readouterr().err
    assert aec.main([*base, "--held-out", "7"]) == 2
    assert "--episodes [7]" in capsys.readouterr().err
    assert not (tmp_path / "x.json").exists()
