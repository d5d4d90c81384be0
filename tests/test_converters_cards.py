"""Dataset cards of the converted corpora and docs/corpora.md (paper Appendix A, data table): Hub format,
licenses and citations from the catalog, every placeholder filled, the motion features defined."""

import json
import re
from pathlib import Path

import pytest
from lerobot.datasets.utils import create_lerobot_dataset_card

from lerobot_ahead.datasets.converters import SOURCES
from lerobot_ahead.datasets.converters.cards import CARDS_DIR, push_kwargs, render_card, split_card

DOCS = Path(__file__).resolve().parents[1] / "docs" / "corpora.md"
MOTION_FACTS = [
    "`observation.motion.front.velocity` | float32 | 392 | px/s",
    "`observation.motion.front.acceleration` | float32 | 392 | px/s^2",
    "16x16 patch of the 14x14 grid",
    "V = A = 0 at an episode's first frame, A = 0 at the second",
    "196 patches x (x, y)",
]


def written_dataset(root: Path) -> tuple[Path, dict]:
    """A dataset folder with the info.json features a converter writes, and its metadata."""
    features = {
        "observation.images.front": {
            "dtype": "video",
            "shape": [224, 224, 3],
            "names": ["height", "width", "channels"],
        },
        "action": {"dtype": "float32", "shape": [7], "names": {"motors": ["x", "y", "z", "r", "p", "yaw", "g"]}},
        "source.episode_id": {"dtype": "string", "shape": [1], "names": None},
        "timestamp": {"dtype": "float32", "shape": [1], "names": None},
    }
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text(json.dumps({"fps": 15, "features": features}))
    metadata = {
        "repo_id": "me/dataset", "command": "lerobot-ahead-convert-corpus --source=x",
        "enrich_motion_command": "enrich", "episodes_written": 2, "frames_written": 30, "skipped": [],
        "settings": {"camera_name": "front", "split": "train"},
        "provenance": {"source_camera": "observation.images.exterior_1_left", "source_repo_id": "lerobot/droid_1.0.1"},
    }  # fmt: skip
    return root, metadata


@pytest.mark.parametrize("name", sorted(SOURCES))
def test_card_is_a_hub_card_with_license_citation_and_motion_definition(name, tmp_path):
    info = SOURCES[name]
    template = (CARDS_DIR / info.card).read_text()
    header, _ = split_card(template)
    assert header["license"] == info.license and header["task_categories"] == ["robotics"]
    assert "LeRobot" in header["tags"]
    card = render_card(info, *written_dataset(tmp_path / name))
    assert not re.search(r"\{\{\w+\}\}", card) and "lerobot-ahead-convert-corpus --source=x" in card
    for fact in MOTION_FACTS:
        assert fact in card, fact
    assert f"--ego_motion={'true' if info.egocentric else 'false'}" in card
    assert "| `action` | float32 | 7 |" in card and "| `source.episode_id` | string | 1 |" in card
    if name != "xarm7_lab":
        assert info.citation in card


def test_push_kwargs_reproduce_the_card_in_lerobots_template(tmp_path):
    card = render_card(SOURCES["epic_kitchens"], *written_dataset(tmp_path / "epic"))
    kwargs = push_kwargs(card)
    assert kwargs["license"] == "cc-by-nc-4.0" and "LeRobot" not in kwargs["tags"] and "egocentric" in kwargs["tags"]
    hub_card = str(create_lerobot_dataset_card(**kwargs))
    assert "license: cc-by-nc-4.0" in hub_card and "Damen2022EPIC" in hub_card
    assert "## Motion features" in hub_card and hub_card.count("## Citation") == 1


def test_docs_list_every_source_and_hub_repo():
    text = DOCS.read_text()
    for info in SOURCES.values():
        assert info.title in text and info.paper_sequences in text
        for repo in info.hub_repos:
            assert repo.repo_id in text, repo.repo_id
    assert re.search(r"lerobot-ahead-convert-corpus --source=ssv2", text)
