"""EPIC-KITCHENS-100 -> LeRobotDataset, one episode per action segment (paper Appendix A, data table), on
samples in each of the corpus' layouts: extracted frames, packed frames (tar), original videos."""

import json
import shutil

import pytest
from fixtures_corpora import (
    EPIC_SEGMENTS,
    convert,
    episode_image,
    episode_rows,
    grey_level,
    level_of,
    make_epic,
    read_back,
    write_epic_annotations,
)

from lerobot_ahead.datasets.converters import EpisodeReadError, MissingColumnError, MissingInputError

LAYOUTS = ("frames", "tar", "video")


@pytest.fixture(scope="module")
def corpora(tmp_path_factory):
    root = tmp_path_factory.mktemp("epic")
    return {layout: make_epic(root / layout, layout) for layout in LAYOUTS}


@pytest.mark.parametrize("layout", LAYOUTS)
def test_segments_become_episodes_at_half_the_rate(corpora, layout, tmp_path):
    dataset = read_back(convert("epic_kitchens", corpora[layout], tmp_path / "epic", fps=25))
    assert dataset.meta.fps == 25 and dataset.meta.total_episodes == len(EPIC_SEGMENTS)
    for episode, (narration_id, _, start, stop, narration, _, verb_class, _, noun_class) in enumerate(EPIC_SEGMENTS):
        rows = episode_rows(dataset, episode)
        assert len(rows) == (stop - start + 1) // 2  # 50 fps -> 25 fps
        assert rows[0]["task"] == narration and rows[0]["source.episode_id"] == narration_id
        assert int(rows[0]["epic.verb_class"]) == verb_class and int(rows[0]["epic.noun_class"]) == noun_class
        last = len(rows) - 1
        assert abs(grey_level(episode_image(dataset, episode, last)) - level_of(start + 2 * last)) < 4


def test_default_rate_is_30_fps_and_the_source_is_egocentric(corpora, tmp_path):
    out = convert("epic_kitchens", corpora["frames"], tmp_path / "epic30", output={"max_episodes": 1})
    dataset = read_back(out)
    assert dataset.meta.fps == 30 and len(episode_rows(dataset, 0)) == 24  # 40 frames at 50 fps = 0.8 s
    metadata = json.loads((out / "meta" / "ahead_source.json").read_text())
    assert metadata["egocentric"] and "--ego_motion=true" in metadata["enrich_motion_command"]
    assert "license: cc-by-nc-4.0" in (out / "README.md").read_text()


def test_missing_column_names_column_and_file(corpora, tmp_path):
    annotations = tmp_path / "annotations"
    write_epic_annotations(annotations)
    csv_path = annotations / "EPIC_100_train.csv"
    csv_path.write_text(csv_path.read_text().replace("narration,verb,", "text,verb,", 1))
    with pytest.raises(MissingColumnError, match=r"'narration'.*EPIC_100_train\.csv|EPIC_100_train\.csv.*'narration'"):
        convert("epic_kitchens", corpora["frames"], tmp_path / "out", annotations=str(annotations))


def test_frame_rate_of_frame_folders_comes_from_video_info_or_the_flag(corpora, tmp_path):
    corpus = tmp_path / "no_info"
    shutil.copytree(corpora["frames"], corpus)
    (corpus / "epic-kitchens-100-annotations" / "EPIC_100_video_info.csv").unlink()
    with pytest.raises(MissingInputError, match="--source_fps"):
        convert("epic_kitchens", corpus, tmp_path / "a")
    out = convert("epic_kitchens", corpus, tmp_path / "b", output={"max_episodes": 1}, source_fps=50, fps=25)
    assert len(episode_rows(read_back(out), 0)) == 20


def test_missing_frames_list_the_paths_tried(corpora, tmp_path):
    corpus = tmp_path / "annotations_only"
    shutil.copytree(corpora["frames"] / "epic-kitchens-100-annotations", corpus / "epic-kitchens-100-annotations")
    with pytest.raises(MissingInputError, match=r"(?s)P01_01.*rgb_frames.*videos/P01_01.MP4"):
        convert("epic_kitchens", corpus, tmp_path / "out")


def test_rate_above_the_video_is_refused(corpora, tmp_path):
    with pytest.raises(EpisodeReadError, match="never repeated"):
        convert("epic_kitchens", corpora["video"], tmp_path / "out", fps=60)
