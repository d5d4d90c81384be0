"""benchmarks/policy_success.py: a tiny untrained ACT in dyn_conveyor, through LeRobot's eval_policy."""

import itertools
import json
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import policy_success as ps


def test_chunks_are_contiguous_and_cover_every_episode():
    assert ps.chunk_ranges(5, 2) == [(0, 2), (2, 5)]
    assert ps.chunk_ranges(1, 4) == [(0, 1)]
    ranges = ps.chunk_ranges(100, 3)
    assert ranges[0][0] == 0 and ranges[-1][1] == 100
    assert all(a[1] == b[0] for a, b in itertools.pairwise(ranges))


def test_cell_record_resume_and_markdown(tmp_path, tiny_act_policy, capsys):
    out = tmp_path / "policy_success.json"
    argv = [
        f"--policy.path={tiny_act_policy}",
        "--label=tiny_act",
        "--env=dyn_conveyor",
        "--regime=constant",
        "--speeds",
        "10",
        "--latency-ms=90",
        "--episodes=2",
        "--seed-base=100000",
        "--episode-length=8",
        "--n-action-steps=3",
        "--workers=1",
        "--videos=1",
        f"--video-dir={tmp_path / 'videos'}",
        f"--out={out}",
    ]
    assert ps.main(argv) == 0
    (record,) = json.loads(out.read_text())["results"]
    assert record["key"] == "tiny_act|train_seed=-|dyn_conveyor|constant|10cm/s|90ms|nas=3|len=8"
    assert (record["label"], record["env"], record["regime"]) == ("tiny_act", "dyn_conveyor", "constant")
    assert (record["speed_cm_s"], record["latency_ms"], record["n_action_steps"]) == (10.0, 90.0, 3)
    assert record["policy_path"] == str(tiny_act_policy) and record["policy_type"] == "act"
    assert record["episodes"] == 2 and record["seed_range"] == [100000, 100001]
    assert record["successes"] == sum(record["successes_by_seed"]) and record["rate"] == record["successes"] / 2
    assert record["stderr"] == pytest.approx((record["rate"] * (1 - record["rate"]) / 2) ** 0.5)
    assert all(1 <= n <= 8 for n in record["episode_lengths"])
    assert record["mean_episode_length"] == pytest.approx(sum(record["episode_lengths"]) / 2)
    assert record["steps"] == sum(record["episode_lengths"]) and record["seconds_per_step"] > 0
    assert record["seconds"] > 0
    (video,) = record["videos"]
    assert Path(video).is_file() and "seed_100000" in video

    capsys.readouterr()
    finished = record["finished_at"]
    assert ps.main(argv) == 0  # resumable: the cell is in the JSON, nothing runs
    assert "0 to run" in capsys.readouterr().out
    assert json.loads(out.read_text())["results"][0]["finished_at"] == finished

    assert ps.main(["--markdown", str(out)]) == 0
    table = capsys.readouterr().out
    assert "| method | env | regime |" in table
    assert f"| tiny_act | dyn_conveyor | constant | 10 | 90 | 3 | 2 | {record['pc_success']:.1f} ± " in table


def test_bad_inputs_fail_clearly_and_leave_the_json_alone(tmp_path, tiny_act_policy, capsys):
    out = tmp_path / "results.json"
    out.write_text('{"results": []}')
    base = ["--label=x", "--episodes=1", "--workers=1", f"--out={out}"]
    assert ps.main([f"--policy.path={tmp_path / 'missing'}", *base]) == 2
    assert "no such directory" in capsys.readouterr().err
    assert ps.main([f"--policy.path={tiny_act_policy}", "--env", "dyn_nowhere", *base]) == 2
    assert "valid envs: dyn_beam, dyn_conveyor, dyn_pole_push, dyn_rolling_ball" in capsys.readouterr().err
    assert ps.main([f"--policy.path={tiny_act_policy}", "--speeds", "99", *base]) == 2
    assert "outside dyn_conveyor's physical range [0, 40.0]" in capsys.readouterr().err
    assert out.read_text() == '{"results": []}'


def test_gripper_levels_snap_a_loaded_checkpoint_and_are_in_the_cell_key(backbone_path):
    """--gripper-levels: the checkpoint's postprocessor gets the snapping step just before its CPU step (once,
    however often it is applied), and the cell key says so (other keys stay as they were)."""
    import torch

    from lerobot_ahead.policies.processor_pipelines import GripperLevelsProcessorStep

    env_cfg = ps.make_env_config("dyn_conveyor", 0.0, "constant", None, None)
    cell = {"policy_path": backbone_path, "n_action_steps_override": None, "device": "cpu"}
    policy_cfg, _, _, post, _, _ = ps._load_policy({**cell, "gripper_levels": [0.0, 0.2, 1.0]}, env_cfg)
    post = ps.with_gripper_levels(post, policy_cfg, [0.0, 1.0])
    snapping = [step for step in post.steps if isinstance(step, GripperLevelsProcessorStep)]
    assert len(snapping) == 1 and snapping[0].levels == [0.0, 1.0] and post.steps[-2] is snapping[0]
    executed = post(torch.tensor([[0.1, 0.2, 0.3, 0.4, 0.45]]))
    torch.testing.assert_close(executed[0, :4], torch.tensor([0.1, 0.2, 0.3, 0.4]))
    assert executed[0, 4].item() == 0.0
    base = {"label": "m", "env": "dyn_conveyor", "regime": "constant", "speed_cm_s": 0.0, "latency_ms": 158.0}
    base |= {"n_action_steps": 1, "episode_length": 300}
    assert ps.cell_key(base) == "m|train_seed=-|dyn_conveyor|constant|0cm/s|158ms|nas=1|len=300"
    assert ps.cell_key({**base, "oracle_object_lead_s": 0.0}) == ps.cell_key(base)
    assert ps.cell_key({**base, "oracle_object_lead_s": 0.25}).endswith("|len=300|oracle_lead=0.25s")
    scaled = {**base, "oracle_object_lead_s": 1.0, "oracle_lead_full_distance_cm": 15.0}
    assert ps.cell_key(scaled).endswith("|oracle_lead=1s@15cm")
    assert ps.cell_key({**base, "gripper_levels": [0.0, 0.2, 1.0]}).endswith("|len=300|grip=0,0.2,1")


def test_oracle_lead_reaches_the_env_and_names_the_cell(tmp_path, tiny_act_policy, monkeypatch, capsys):
    """--oracle-object-lead-s: every frame the policy sees is rendered with the target shifted ahead (counted
    here), the record and key carry the lead; a negative lead is refused before anything runs."""
    from lerobot_ahead.envs.dynamic_scene_env import DynamicSceneEnv

    leads = []
    monkeypatch.setattr(DynamicSceneEnv, "_shift_target_in_scene", lambda self, lead: leads.append(lead))
    out = tmp_path / "oracle.json"
    argv = [f"--policy.path={tiny_act_policy}", "--label=tiny_act", "--speeds", "10", "--episodes=1", "--workers=1"]
    argv += ["--episode-length=3", "--latency-ms=90", f"--out={out}"]
    assert ps.main([*argv, "--oracle-object-lead-s", "0.5"]) == 0
    (record,) = json.loads(out.read_text())["results"]
    assert record["oracle_object_lead_s"] == 0.5 and record["key"].endswith("|oracle_lead=0.5s")
    assert len(leads) >= 3 and set(leads) == {0.5}  # the reset frame and one per step
    assert ps.main([*argv, "--oracle-object-lead-s", "-1", "--fresh"]) == 2
    assert "--oracle-object-lead-s" in capsys.readouterr().err
    # Scaled by the hand's distance: at 1000 cm full distance the cup (tens of cm away) gets a small lead.
    leads.clear()
    assert ps.main([*argv, "--oracle-object-lead-s", "0.5", "--oracle-lead-full-distance-cm", "1000"]) == 0
    scaled = json.loads(out.read_text())["results"][-1]
    assert scaled["oracle_lead_full_distance_cm"] == 1000 and scaled["key"].endswith("|oracle_lead=0.5s@1000cm")
    assert leads and all(0.0 < lead < 0.05 for lead in leads)
    mixed = ps.build_cells(
        ps.parse_args([*argv, "--oracle-object-lead-s", "0", "0.5", "--oracle-lead-full-distance-cm", "10", "20"])
    )
    assert sorted(ps.cell_key(c).split("|")[-1] for c in mixed) == [
        "len=3",
        "oracle_lead=0.5s@10cm",
        "oracle_lead=0.5s@20cm",
    ]
    assert ps.main([*argv, "--oracle-lead-full-distance-cm", "10", "--fresh"]) == 2
    assert "--oracle-object-lead-s > 0" in capsys.readouterr().err
    # --oracle-splice: needs a lead, names its cell, and an AHEAD policy (this one is not)
    assert ps.main([*argv, "--oracle-splice", "--fresh"]) == 2
    assert "--oracle-splice" in capsys.readouterr().err
    spliced = ps.build_cells(ps.parse_args([*argv, "--oracle-object-lead-s", "0.5", "--oracle-splice"]))
    assert [ps.cell_key(c).split("|")[-1] for c in spliced] == ["oracle_splice"]
    blended = ps.build_cells(
        ps.parse_args([*argv, "--oracle-object-lead-s", "0.5", "--oracle-splice", "--oracle-splice-blend", "0.5"])
    )
    assert [ps.cell_key(c).split("|")[-1] for c in blended] == ["oracle_splice@blend=0.5"]
    for bad in (["--oracle-splice", "--oracle-splice-blend", "1.5"], ["--oracle-splice-blend", "0.5"]):
        assert ps.main([*argv, "--oracle-object-lead-s", "0.5", *bad, "--fresh"]) == 2
        assert "--oracle-splice-blend" in capsys.readouterr().err
    copied = ps.build_cells(
        ps.parse_args([*argv, "--oracle-object-lead-s", "0.5", "--oracle-splice", "--oracle-splice-copy"])
    )
    assert [ps.cell_key(c).split("|")[-1] for c in copied] == ["oracle_splice@copy"]
    assert ps.main([*argv, "--oracle-object-lead-s", "0.5", "--oracle-splice-copy", "--fresh"]) == 2
    assert "--oracle-splice-copy" in capsys.readouterr().err
    latent = ps.build_cells(
        ps.parse_args([*argv, "--oracle-object-lead-s", "0.5", "--oracle-splice", "--oracle-splice-latent"])
    )
    assert [ps.cell_key(c).split("|")[-1] for c in latent] == ["oracle_splice@latent"]
    assert ps.main([*argv, "--oracle-object-lead-s", "0.5", "--oracle-splice-latent", "--fresh"]) == 2
    assert "--oracle-splice-latent" in capsys.readouterr().err
    with pytest.raises(ps.BenchmarkInputError, match="needs an AHEAD policy"):
        ps.run_chunk(spliced[0], 0, 1)
