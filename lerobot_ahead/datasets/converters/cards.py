"""Dataset cards of the converted corpora, and the keyword arguments that hand them to ``push_to_hub``.

Paper Appendix A, "Training Protocol" (the data table). The cards live in the repository's
``datasets_cards/<source>.md``: a Hub card (YAML header: license, ``task_categories: [robotics]``,
``tags: [LeRobot, ...]``) whose body has ``{{placeholders}}`` filled here from the written dataset
(exact command, counts, the feature table built from ``meta/info.json``). The filled card is the
output's ``README.md``. ``LeRobotDataset.push_to_hub`` builds its own card from LeRobot's template;
:func:`push_kwargs` splits ours into the arguments that template takes (license, tags, description,
citation), so the pushed card carries the same text.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import yaml

from lerobot_ahead.datasets.converters.sources import SourceInfo

CARDS_DIR = Path(__file__).resolve().parents[3] / "datasets_cards"
PLACEHOLDER = re.compile(r"\{\{(\w+)\}\}")

BOOKKEEPING_DESCRIPTIONS = {
    "timestamp": "seconds since the episode's first frame (frame_index / fps)",
    "frame_index": "frame number within the episode, from 0",
    "episode_index": "episode number in this dataset",
    "index": "frame number in this dataset",
    "task_index": "index of the frame's task text in meta/tasks.parquet",
}
FEATURE_DESCRIPTIONS = {
    "source.episode_id": "the episode's identifier in the source (see Source above)",
    "ssv2.template_index": "Something-Something V2 class (0-173): the index of the label's template in labels.json",
    "epic.verb_class": "EPIC-KITCHENS-100 verb class of the action segment (verb_class column)",
    "epic.noun_class": "EPIC-KITCHENS-100 main noun class of the action segment (noun_class column)",
    "calvin.frame_id": "number of the CALVIN episode_XXXXXXX.npz file the frame comes from",
    "action.relative": "CALVIN rel_actions: TCP position and Euler deltas scaled to [-1, 1] (x50, x20), gripper",
    "observation.environment_state": "CALVIN scene_obs (24): door, drawer, button, switch, lightbulb, green light, "
    "then x, y, z and Euler x, y, z of the red, blue and pink blocks",
}
SOURCE_FEATURE_DESCRIPTIONS = {
    "calvin": {
        "action": "CALVIN actions: absolute TCP target x, y, z [m], Euler x, y, z [rad], gripper (-1 close, 1 open)",
        "observation.state": "CALVIN robot_obs: TCP x, y, z [m], Euler x, y, z [rad], gripper width [m], "
        "7 joint angles [rad], last gripper action",
    },
    "droid": {
        "action": "joint position targets (7, rad) and gripper position (0 open, 1 closed)",
        "observation.state": "joint positions (7, rad) and gripper position",
        "is_first": "true at the episode's first step (RLDS)",
        "is_last": "true at the episode's last step (RLDS)",
        "is_terminal": "true at a terminal last step (RLDS)",
        "language_instruction": "the episode's instruction (also LeRobot's task)",
        "language_instruction_2": "an alternative instruction, empty if none",
        "language_instruction_3": "an alternative instruction, empty if none",
        "action.original": "DROID's RLDS action, as released",
        "discount": "RLDS discount",
        "reward": "RLDS reward",
        "task_category": "per-episode metadata of the release",
        "building": "per-episode metadata: where it was recorded",
        "collector_id": "per-episode metadata: who recorded it",
        "date": "per-episode metadata: when it was recorded",
        "is_episode_successful": "whether the episode succeeded (filter of --success_only)",
        **{
            f"camera_extrinsics.{camera}": f"pose of camera {camera} (x, y, z [m], roll, pitch, yaw [rad])"
            for camera in ("wrist_left", "exterior_1_left", "exterior_2_left")
        },
    },
}


def template_path(info: SourceInfo) -> Path:
    return CARDS_DIR / info.card


def describe_feature(source: str, key: str, feature: dict[str, Any]) -> str:
    if key in BOOKKEEPING_DESCRIPTIONS:
        return BOOKKEEPING_DESCRIPTIONS[key]
    if feature["dtype"] == "video":
        return "the camera, RGB video (see Camera above)"
    described = SOURCE_FEATURE_DESCRIPTIONS.get(source, {}).get(key) or FEATURE_DESCRIPTIONS.get(key)
    if described:
        return described
    names = feature.get("names")
    if isinstance(names, dict):
        names = next(iter(names.values()), None)
    return "kept as the source dataset has it" + (f" ({', '.join(map(str, names))})" if isinstance(names, list) else "")


def features_table(source: str, features: dict[str, dict]) -> str:
    """Markdown table of every feature of ``meta/info.json``."""
    rows = ["| key | dtype | shape | meaning |", "|---|---|---|---|"]
    for key, feature in features.items():
        shape = "x".join(str(s) for s in feature["shape"])
        rows.append(f"| `{key}` | {feature['dtype']} | {shape} | {describe_feature(source, key, feature)} |")
    return "\n".join(rows)


def frame_size(features: dict[str, dict]) -> str:
    """``224x224`` for the (first) camera of ``features``."""
    cameras = [f["shape"] for f in features.values() if f["dtype"] == "video"]
    return "x".join(str(s) for s in cameras[0][:2]) if cameras else "no camera"


def card_context(info: SourceInfo, dataset_root: Path, metadata: dict[str, Any]) -> dict[str, str]:
    features = json.loads((dataset_root / "meta" / "info.json").read_text())["features"]
    fps = json.loads((dataset_root / "meta" / "info.json").read_text())["fps"]
    provenance = metadata.get("provenance", {})
    settings = metadata.get("settings", {})
    return {
        "repo_id": str(metadata.get("repo_id", "")),
        "command": metadata["command"],
        "enrich_command": metadata["enrich_motion_command"],
        "episodes": str(metadata["episodes_written"]),
        "frames": str(metadata["frames_written"]),
        "skipped": str(len(metadata["skipped"])),
        "fps": str(fps),
        "frame_size": frame_size(features),
        "camera_key": f"observation.images.{settings.get('camera_name', 'front')}",
        "camera_name": str(settings.get("camera_name", "front")),
        "source_camera": str(provenance.get("source_camera", "")),
        "source_repo": str(provenance.get("source_repo_id", settings.get("input", ""))),
        "splits": ", ".join(provenance.get("splits", [])) or str(settings.get("split", "")),
        "features_table": features_table(info.name, features),
    }


def fill(template: str, context: dict[str, str]) -> str:
    """Replace every ``{{name}}``; an unknown name is an error (a card must never ship one)."""

    def value(match: re.Match) -> str:
        if match.group(1) not in context:
            raise KeyError(f"card placeholder {{{{{match.group(1)}}}}} has no value; known: {sorted(context)}")
        return context[match.group(1)]

    return PLACEHOLDER.sub(value, template)


def render_card(info: SourceInfo, dataset_root: Path, metadata: dict[str, Any]) -> str:
    """The filled card of a written dataset (a minimal one if the repository's card is not installed)."""
    path = template_path(info)
    if path.is_file():
        template = path.read_text()
    else:  # installed without the repository's datasets_cards/: header, provenance and features only
        template = (
            f"---\nlicense: {info.license}\ntask_categories:\n- robotics\ntags:\n- LeRobot\n---\n\n"
            f"# {info.title} for AHEAD\n\nProduced by `{{{{command}}}}`. {info.license_note}\n\n"
            f"## Features\n\n{{{{features_table}}}}\n\n## Citation\n\n```bibtex\n{info.citation}\n```\n"
        )
    return fill(template, card_context(info, dataset_root, metadata))


def split_card(card: str) -> tuple[dict[str, Any], str]:
    """``(YAML header, body)`` of a Hub card."""
    if not card.startswith("---\n"):
        raise ValueError("a Hub card starts with a YAML header between '---' lines")
    header, body = card[4:].split("\n---\n", 1)
    return yaml.safe_load(header), body.strip() + "\n"


def push_kwargs(card: str) -> dict[str, Any]:
    """Keyword arguments of ``LeRobotDataset.push_to_hub`` that reproduce ``card`` in LeRobot's template.

    LeRobot adds the ``LeRobot`` tag, the info.json structure and a Citation section itself, so the
    body's own ``## Citation`` section goes to ``citation_bibtex`` instead of the description.
    """
    header, body = split_card(card)
    description, _, citation = body.partition("\n## Citation")
    bibtex = re.search(r"```bibtex\n(.*?)```", citation, re.S)
    kwargs: dict[str, Any] = {
        "license": header["license"],
        "tags": [t for t in header.get("tags", []) if t != "LeRobot"],
        "dataset_description": description.strip(),
    }
    if bibtex:
        kwargs["citation_bibtex"] = bibtex.group(1).strip()
    return kwargs
