"""LeRobot-format sources (DROID, Bridge V2, the OXE xArm subset, CALVIN ports) -> one fixed-camera
LeRobotDataset each (paper Appendix A, data table). Fixtures: tiny local datasets with the feature keys
of the Hub ports (DROID's from LeRobot's port_droid.py)."""

import json
import shutil

import numpy as np
import pytest
from fixtures_corpora import (
    DROID_FEATURES,
    convert,
    downgrade_to_v21,
    episode_image,
    episode_rows,
    fast_episode,
    grey_level,
    level_of,
    make_lerobot_source,
    read_back,
)

from lerobot_ahead.datasets.converters import InvalidSourceError, MissingInputError

FRONT = "observation.images.front"


@pytest.fixture(scope="module")
def sources(tmp_path_factory):
    root = tmp_path_factory.mktemp("hub")
    return {name: make_lerobot_source(root / name, name) for name in ("droid", "bridge_v2", "oxe_xarm", "calvin")}


@pytest.fixture(scope="module")
def droid(sources, tmp_path_factory):
    return read_back(convert("droid", sources["droid"], tmp_path_factory.mktemp("out") / "droid"))


def test_droid_keeps_successful_episodes_the_exterior_camera_and_every_other_feature(droid):
    assert droid.meta.fps == 15 and droid.meta.robot_type == "Franka"
    assert droid.meta.total_episodes == 2  # source episode 1 failed
    cameras = [k for k, f in droid.meta.features.items() if f["dtype"] == "video"]
    assert cameras == [FRONT] and tuple(droid.meta.features[FRONT]["shape"]) == (224, 224, 3)
    kept = {k for k, f in DROID_FEATURES.items() if f["dtype"] != "video"}
    assert kept | {"source.episode_id"} <= set(droid.meta.features)
    rows = episode_rows(droid, 1)
    assert rows[0]["source.episode_id"] == "2" and rows[0]["task"] == "droid task 2"
    assert (
        np.allclose(rows[4]["action"], 204) and rows[4]["language_instruction"] == "language_instruction of episode 2"
    )
    assert abs(grey_level(episode_image(droid, 1, 4)) - (level_of(4) + 40)) < 4  # exterior_1_left, not the wrist


def test_droid_subsampling_keeps_rows_and_frames_together(sources, tmp_path):
    out = convert("droid", sources["droid"], tmp_path / "droid5", fps=5, success_only=False)
    assert json.loads((out / "meta" / "info.json").read_text())["fps"] == 5
    rows, frames = fast_episode(out, 0, frames=(2,))
    assert [float(a[0]) for a in rows["action"]] == [0, 3, 6, 9]
    assert abs(float(np.median(frames[0])) - (level_of(6) + 40)) < 4


@pytest.mark.parametrize(("source", "level_offset"), [("bridge_v2", 0), ("oxe_xarm", 0), ("calvin", 0)])
def test_fixed_camera_of_each_port_is_selected(sources, source, level_offset, tmp_path):
    out = convert(source, sources[source], tmp_path / source, image_size=0)
    dataset = read_back(out)
    metadata = json.loads((out / "meta" / "ahead_source.json").read_text())
    assert metadata["egocentric"] is False and metadata["enrich_motion_command"].endswith("--ego_motion=false")
    camera = {"bridge_v2": "image_0", "oxe_xarm": "image", "calvin": "rgb_static"}[source]
    assert metadata["provenance"]["source_camera"] == f"observation.images.{camera}"
    assert [k for k, f in dataset.meta.features.items() if f["dtype"] == "video"] == [FRONT]
    rows = episode_rows(dataset, 0)
    assert np.allclose(rows[3]["observation.state"], 3) and rows[0]["task"] == f"{source} task 0"
    assert abs(grey_level(episode_image(dataset, 0, 3)) - (level_of(3) + level_offset)) < 4


def test_camera_choice_errors_list_the_cameras(sources, tmp_path):
    with pytest.raises(InvalidSourceError, match=r"exterior_1_left.*--camera"):
        convert("oxe_xarm", sources["droid"], tmp_path / "a")
    with pytest.raises(InvalidSourceError, match="not a video feature"):
        convert("droid", sources["droid"], tmp_path / "b", camera="observation.images.top")


def test_v21_port_asks_for_lerobots_conversion(sources, tmp_path):
    old = downgrade_to_v21(shutil.copytree(sources["bridge_v2"], tmp_path / "bridge_v21"))
    with pytest.raises(InvalidSourceError, match="convert_dataset_v21_to_v30"):
        convert("bridge_v2", old, tmp_path / "out")


def test_bad_rate_or_path_is_refused(sources, tmp_path):
    with pytest.raises(InvalidSourceError, match="divisor of 15"):
        convert("droid", sources["droid"], tmp_path / "a", fps=4)
    with pytest.raises(MissingInputError, match=r"meta/info\.json"):
        convert("droid", tmp_path / "nothing_here", tmp_path / "b")
