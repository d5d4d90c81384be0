"""The ~200 in-lab xArm 7 trajectories (paper Appendix A, "Training Protocol", Phase 3: the short
fine-tuning on the deployment setup): already LeRobotDatasets, recorded with
``lerobot-record --robot.type=xarm7``, so they are enriched as they are. This module checks that a
recording has the features the rest of the pipeline expects, as ``lerobot-record`` writes them from
``XArm7.observation_features`` / ``action_features``:

- ``robot_type`` ``xarm7``, 30 fps (the paper's control rate);
- at least one camera ``observation.images.<name>``, video, 224 x 224 x 3 (``--robot.image_size``
  default; the paper's D435 downsampled to the VLA input);
- ``observation.state`` float32 with names ``joint_1.pos .. joint_7.pos, ee.x, ee.y, ee.z, ee.roll,
  ee.pitch, ee.yaw[, gripper.pos]`` (rad, m, gripper 0 closed .. 1 open);
- ``action`` float32 with names ``joint_1.pos .. joint_7.pos[, gripper.pos]`` (control mode joint)
  or ``ee.x .. ee.yaw[, gripper.pos]`` (control mode ee).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from lerobot_ahead.datasets.converters.errors import MissingInputError

EXPECTED_FPS = 30
EXPECTED_IMAGE = (224, 224, 3)
PAPER_EPISODES = 200


def expected_names() -> tuple[list[str], list[list[str]]]:
    """``(state names, accepted action names)`` for a recording with the gripper."""
    from lerobot_ahead.robots.xarm7.xarm7 import EE_KEYS, GRIPPER_KEY, JOINT_KEYS

    state = [*JOINT_KEYS, *EE_KEYS, GRIPPER_KEY]
    return state, [[*JOINT_KEYS, GRIPPER_KEY], [*EE_KEYS, GRIPPER_KEY]]


def _without_gripper(names: list[str]) -> list[str]:
    return [n for n in names if n != "gripper.pos"]


def _check_vector(features: dict, key: str, accepted: list[list[str]]) -> list[str]:
    feature = features.get(key)
    if feature is None:
        return [f"no {key} feature"]
    names = list(feature.get("names") or [])
    options = accepted + [_without_gripper(a) for a in accepted]
    if feature["dtype"] != "float32" or names not in options:
        return [
            f"{key} is {feature['dtype']} {names}; expected float32 with names one of {accepted} (gripper optional)"
        ]
    return []


def validate_xarm7_lab(root: Path) -> tuple[list[str], list[str], dict[str, Any]]:
    """``(problems, warnings, info)`` of the dataset at ``root``; no problems means ready to enrich."""
    info_path = root / "meta" / "info.json"
    if not info_path.is_file():
        raise MissingInputError(f"no LeRobotDataset at {root} ({info_path} is missing); pass --input=<its folder>")
    info = json.loads(info_path.read_text())
    features = info["features"]
    problems: list[str] = []
    warnings: list[str] = []
    if info.get("robot_type") != "xarm7":
        problems.append(
            f"robot_type is {info.get('robot_type')!r}, expected 'xarm7' (lerobot-record --robot.type=xarm7)"
        )
    if info.get("fps") != EXPECTED_FPS:
        problems.append(f"fps is {info.get('fps')}, expected {EXPECTED_FPS}")
    cameras = {k: f for k, f in features.items() if k.startswith("observation.images.")}
    good = [k for k, f in cameras.items() if f["dtype"] == "video" and tuple(f["shape"]) == EXPECTED_IMAGE]
    if not good:
        problems.append(f"no 224x224x3 video camera observation.images.<name> (cameras: {cameras and list(cameras)})")
    elif len(cameras) > 1:
        warnings.append(f"several cameras {list(cameras)}: the enrichment adds motion features for each")
    state, actions = expected_names()
    problems += _check_vector(features, "observation.state", [state])
    problems += _check_vector(features, "action", actions)
    episodes = info.get("total_episodes", 0)
    if not PAPER_EPISODES / 4 <= episodes <= PAPER_EPISODES * 4:
        warnings.append(f"{episodes} episodes; the paper fine-tunes on about {PAPER_EPISODES}")
    return problems, warnings, {"cameras": good, "episodes": episodes, "frames": info.get("total_frames", 0)}
