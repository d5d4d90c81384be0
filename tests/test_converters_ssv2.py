"""Something-Something V2 -> LeRobotDataset (paper Appendix A, data table), on a sample in the real layout."""

import json
import shutil

import numpy as np
import pytest
from fixtures_corpora import (
    SSV2_CLIPS,
    convert,
    episode_image,
    episode_rows,
    grey_level,
    level_of,
    make_ssv2,
    read_back,
)

from lerobot_ahead.datasets.converters import (
    EpisodeReadError,
    InvalidSourceError,
    MissingColumnError,
    MissingInputError,
)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return make_ssv2(tmp_path_factory.mktemp("ssv2") / "something-something-v2")


@pytest.fixture(scope="module")
def converted(corpus, tmp_path_factory):
    out = tmp_path_factory.mktemp("out") / "ssv2"
    return convert("ssv2", corpus, out, output={"episodes_per_shard": 2}, split="train,validation")


def test_one_episode_per_clip_with_label_template_and_frames(converted):
    dataset = read_back(converted)
    assert dataset.meta.fps == 12 and dataset.meta.total_episodes == len(SSV2_CLIPS)
    for episode, (clip_id, label, _, _, count, *_) in enumerate(SSV2_CLIPS):
        rows = episode_rows(dataset, episode)
        assert len(rows) == count
        assert {row["task"] for row in rows} == {label}
        assert rows[0]["source.episode_id"] == clip_id
        assert episode_image(dataset, episode, 0).shape == (3, 224, 224)
        levels = [grey_level(episode_image(dataset, episode, i)) for i in (0, count - 1)]
        assert np.allclose(levels, [level_of(0), level_of(count - 1)], atol=3)
    templates = [int(episode_rows(dataset, e)[0]["ssv2.template_index"]) for e in range(3)]
    assert templates == [93, 47, 104]  # labels.json classes of the three templates


def test_metadata_and_card_say_egocentric(converted):
    metadata = json.loads((converted / "meta" / "ahead_source.json").read_text())
    assert metadata["egocentric"] is True and metadata["source_factor"] == 1
    assert metadata["enrich_motion_command"].endswith("--ego_motion=true")
    card = (converted / "README.md").read_text()
    assert card.startswith("---\nlicense: other\n") and "{{" not in card
    assert "`ssv2.template_index`" in card and "--ego_motion=true" in card


def test_fps_below_the_clips_keeps_every_other_frame(corpus, tmp_path):
    dataset = read_back(convert("ssv2", corpus, tmp_path / "ssv2_6", output={"max_episodes": 1}, fps=6))
    assert dataset.meta.fps == 6 and len(episode_rows(dataset, 0)) == 12
    assert abs(grey_level(episode_image(dataset, 0, 5)) - level_of(10)) < 3


def test_missing_labels_folder_names_the_flag(corpus, tmp_path):
    videos = tmp_path / "videos_only"
    shutil.copytree(corpus / "20bn-something-something-v2", videos)
    with pytest.raises(MissingInputError, match="--annotations"):
        convert("ssv2", videos, tmp_path / "out")


def test_missing_field_names_the_field_and_file(corpus, tmp_path):
    labels = tmp_path / "labels"
    shutil.copytree(corpus / "labels", labels)
    (labels / "train.json").write_text(json.dumps([{"id": "78687", "label": "pushing a pen"}]))
    with pytest.raises(MissingColumnError, match=r"'template'.*train\.json|train\.json.*'template'"):
        convert("ssv2", corpus, tmp_path / "out", annotations=str(labels))


def test_unreadable_clip_fails_or_is_skipped(corpus, tmp_path):
    broken = tmp_path / "broken"
    shutil.copytree(corpus, broken)
    (broken / "20bn-something-something-v2" / "42326.webm").write_bytes(b"not a webm")
    with pytest.raises(EpisodeReadError, match="42326"):
        convert("ssv2", broken, tmp_path / "failed")
    assert not (tmp_path / "failed").exists()
    out = convert("ssv2", broken, tmp_path / "skipped", output={"on_error": "skip"})
    metadata = json.loads((out / "meta" / "ahead_source.json").read_text())
    assert metadata["episodes_written"] == 1 and metadata["skipped"][0]["episode_id"] == "42326"


def test_test_split_and_native_size_are_refused(corpus, tmp_path):
    with pytest.raises(InvalidSourceError, match="no labels"):
        convert("ssv2", corpus, tmp_path / "a", split="test")
    with pytest.raises(InvalidSourceError, match="--image_size"):
        convert("ssv2", corpus, tmp_path / "b", image_size=0)
