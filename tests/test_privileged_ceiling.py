"""benchmarks/privileged_ceiling.py: behaviour cloning from the true cup-to-TCP offset (tiny data, 1 episode)."""

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_STATE

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
import privileged_ceiling

OBJECT = "observation.privileged.object_position"
TASK = "pick up the red cup from the conveyor belt"
LENGTHS = (5, 11)


@pytest.fixture(scope="module")
def recorded(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("ceiling") / "data"
    vector = {"dtype": "float32", "names": None}
    features = {
        OBS_STATE: {**vector, "shape": (12,)},
        ACTION: {**vector, "shape": (5,)},
        OBJECT: {**vector, "shape": (3,)},
    }
    dataset = LeRobotDataset.create("local/ceiling", fps=30, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(0)
    for length, task in zip(LENGTHS, (TASK, "stop the rolling ball"), strict=True):
        for _ in range(length):
            dataset.add_frame({
                OBS_STATE: rng.uniform(-1, 1, 12).astype(np.float32),
                ACTION: rng.uniform(-1, 1, 5).astype(np.float32),
                OBJECT: rng.uniform(-1, 1, 3).astype(np.float32),
                "task": task,
            })  # fmt: skip
        dataset.save_episode()
    dataset.finalize()
    return root


def test_chunks_are_relative_to_the_tcp_and_padded_with_the_episode_end(recorded):
    state, cup, chunk = privileged_ceiling.load_frames("local/ceiling", str(recorded), TASK)
    assert state.shape == (LENGTHS[0], 12) and cup.shape == (LENGTHS[0], 3)  # only the conveyor's frames
    dataset = LeRobotDataset("local/ceiling", root=recorded)
    actions = np.stack([dataset.hf_dataset[i][ACTION].numpy() for i in range(LENGTHS[0])])
    chunk = chunk.reshape(LENGTHS[0], privileged_ceiling.CHUNK, 5)
    for frame in (0, 3):  # frame 3's chunk runs past the episode's last frame (4): padded with its action
        for k in range(privileged_ceiling.CHUNK):
            target = actions[min(frame + k, LENGTHS[0] - 1)]
            np.testing.assert_allclose(chunk[frame, k, :3], target[:3] - state[frame, :3], atol=1e-6)
            yaw = (target[3] - state[frame, 3] + math.pi) % (2 * math.pi) - math.pi
            np.testing.assert_allclose(chunk[frame, k, 3], yaw, atol=1e-6)
            np.testing.assert_allclose(chunk[frame, k, 4], target[4], atol=1e-6)
    with pytest.raises(SystemExit, match="not in"):
        privileged_ceiling.load_frames("local/ceiling", str(recorded), "fold the towel")


def test_cloned_decoder_acts_in_absolute_targets(recorded):
    state, cup, chunk = privileged_ceiling.load_frames("local/ceiling", str(recorded), TASK)
    dims = privileged_ceiling.INPUTS["tcp_zyg"]
    decoder = privileged_ceiling.ClonedDecoder(
        dims, privileged_ceiling.ClonedDecoder.features(state, cup, dims), chunk, 300, 0
    )
    action = decoder.act(state[0], cup[0])
    assert action.shape == (5,) and np.isfinite(action).all()
    first = chunk.reshape(len(state), privileged_ceiling.CHUNK, 5)[0, 0]
    np.testing.assert_allclose(action[:3] - state[0, :3], first[:3], atol=0.3)  # fitted: near its training label


def test_main_writes_one_record_per_input_and_bias(recorded, tmp_path):
    out = tmp_path / "ceiling.json"
    args = ["--dataset.repo_id", "local/ceiling", "--dataset.root", str(recorded), "--inputs", "joints"]
    privileged_ceiling.main([*args, "--bias-cm", "0", "--episodes", "1", "--steps", "20", "--out", str(out)])
    result = json.loads(out.read_text())
    (row,) = result["results"]
    assert (row["inputs"], row["bias_cm"], row["episodes"], row["seed_base"]) == ("joints", 0.0, 1, 100000)
    assert row["successes"] in (0, 1) and "privileged_ceiling.py" in result["meta"]["command"]


def test_collect_frames_rolls_out_the_static_expert_and_keeps_its_successful_episodes():
    state, cup, chunk = privileged_ceiling.collect_frames("dyn_conveyor", 1, 0, 0.0)
    n = len(state)
    assert state.shape == (n, 12) and cup.shape == (n, 3) and chunk.shape == (n, privileged_ceiling.CHUNK * 5)
    assert np.isfinite(chunk).all()
    np.testing.assert_allclose(cup[0], cup[n // 4], atol=1e-3)  # a static cup: still until the hand takes it
    gripper = chunk.reshape(n, privileged_ceiling.CHUNK, 5)[:, 0, 4]
    assert gripper[0] == 0.0 and gripper[-1] == 1.0  # opens to reach, ends holding the lifted cup
