"""CALVIN's own release format (npz frames, language annotations) -> LeRobotDataset (paper Appendix A)."""

import numpy as np
import pytest
from fixtures_corpora import (
    CALVIN_WINDOWS,
    convert,
    episode_image,
    episode_rows,
    grey_level,
    level_of,
    make_calvin,
    read_back,
)

from lerobot_ahead.datasets.converters import MissingInputError


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return make_calvin(tmp_path_factory.mktemp("calvin"))


def test_language_windows_become_episodes_with_actions_and_state(corpus, tmp_path):
    dataset = read_back(convert("calvin", corpus, tmp_path / "calvin"))
    assert dataset.meta.fps == 30 and dataset.meta.total_episodes == len(CALVIN_WINDOWS)
    for episode, ((start, end), text) in enumerate(CALVIN_WINDOWS):
        rows = episode_rows(dataset, episode)
        assert len(rows) == end - start + 1 and rows[0]["task"] == text
        assert [int(r["calvin.frame_id"]) for r in rows] == list(range(start, end + 1))
        assert np.allclose(rows[2]["action"], start + 2) and np.allclose(rows[2]["observation.state"], start + 2)
        assert np.allclose(rows[2]["observation.environment_state"], -(start + 2))
        assert np.allclose(rows[2]["action.relative"], (start + 2) / 100)
    assert abs(grey_level(episode_image(dataset, 1, 3)) - level_of(CALVIN_WINDOWS[1][0][0] + 3)) < 4


def test_subsampling_by_stride(corpus, tmp_path):
    dataset = read_back(convert("calvin", corpus / "training", tmp_path / "calvin10", fps=10))
    assert dataset.meta.fps == 10
    assert [int(r["calvin.frame_id"]) for r in episode_rows(dataset, 1)] == list(range(6, 20, 3))


def test_missing_annotations_name_the_file(corpus, tmp_path):
    with pytest.raises(MissingInputError, match=r"auto_lang_ann\.npy"):
        convert("calvin", corpus, tmp_path / "out", split="validation")
