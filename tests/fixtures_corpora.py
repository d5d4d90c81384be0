"""Tiny samples of the pretraining corpora in their exact on-disk layout and schema (paper Appendix A,
data table), built in code: real file and folder names, real annotation fields and CSV columns, real
LeRobot feature keys of the Hub ports (DROID from LeRobot's port_droid.py; Bridge V2, OXE and CALVIN
ports as best known, see docs/corpora.md). Pixels are synthetic.

Frames carry their own identity so that tests can check which source frame landed where: a uniform
grey level (robust to JPEG and video coding) plus a bright square moving right by 4 px per frame.
"""

from __future__ import annotations

import csv
import json
import tarfile
from pathlib import Path

import av
import cv2
import numpy as np

EPIC_COLUMNS = [
    "narration_id", "participant_id", "video_id", "narration_timestamp", "start_timestamp", "stop_timestamp",
    "start_frame", "stop_frame", "narration", "verb", "verb_class", "noun", "noun_class", "all_nouns",
    "all_noun_classes",
]  # fmt: skip


def grey_frame(level: int, height: int, width: int, square_x: int | None = None) -> np.ndarray:
    """uint8 RGB frame of grey ``level`` with an optional white 12 px square at column ``square_x``."""
    frame = np.full((height, width, 3), level, np.uint8)
    if square_x is not None:
        x = square_x % max(1, width - 12)
        frame[height // 3 : height // 3 + 12, x : x + 12] = 255
    return frame


def level_of(number: int) -> int:
    """The grey level that frame ``number`` of a fixture carries (distinct for numbers 0..60)."""
    return 8 + 4 * (number % 61)


def write_video(path: Path, frames: list[np.ndarray], fps: int, codec: str) -> Path:
    """Encode ``frames`` with PyAV (``libvpx-vp9``/``libvpx`` for .webm, ``libx264`` for .MP4)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    height, width = frames[0].shape[:2]
    with av.open(str(path), "w", format="webm" if path.suffix == ".webm" else "mp4") as container:
        stream = container.add_stream(codec, rate=fps)
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        stream.options = {"deadline": "realtime", "cpu-used": "8"} if "vpx" in codec else {"preset": "ultrafast"}
        for frame in frames:
            container.mux(stream.encode(av.VideoFrame.from_ndarray(frame, format="rgb24")))
        container.mux(stream.encode())
    return path


# ---------------------------------------------------------------------- Something-Something V2
SSV2_CLIPS = [  # id, label, template, placeholders, frames, width, codec, split
    ("78687", "pushing a pen from left to right", "Pushing [something] from left to right", ["a pen"], 24, 320,
     "libvpx-vp9", "train"),
    ("42326", "moving a cup up", "Moving [something] up", ["a cup"], 18, 427, "libvpx", "train"),
    ("3694", "putting a spoon into a mug", "Putting [something] into [something]", ["a spoon", "a mug"], 30, 352,
     "libvpx-vp9", "validation"),
]  # fmt: skip
SSV2_CLASSES = {"Pushing something from left to right": "93", "Moving something up": "47",
                "Putting something into something": "104", "Throwing something": "151"}  # fmt: skip


def make_ssv2(root: Path) -> Path:
    """``root/20bn-something-something-v2/<id>.webm`` (240 px high, 12 fps) and ``root/labels/*.json``."""
    for clip_id, _, _, _, count, width, codec, _ in SSV2_CLIPS:
        frames = [grey_frame(level_of(i), 240, width, 4 * i) for i in range(count)]
        write_video(root / "20bn-something-something-v2" / f"{clip_id}.webm", frames, 12, codec)
    labels = root / "labels"
    labels.mkdir(parents=True, exist_ok=True)
    (labels / "labels.json").write_text(json.dumps(SSV2_CLASSES, indent=1))
    for split in ("train", "validation"):
        entries = [
            {"id": i, "label": label, "template": template, "placeholders": placeholders}
            for i, label, template, placeholders, *_, s in SSV2_CLIPS
            if s == split
        ]
        (labels / f"{split}.json").write_text(json.dumps(entries))
    (labels / "test.json").write_text(json.dumps([{"id": "1420"}]))
    return root


# ---------------------------------------------------------------------- EPIC-KITCHENS-100
EPIC_SEGMENTS = [  # narration_id, video_id, start_frame, stop_frame, narration, verb, verb_class, noun, noun_class
    ("P01_01_0", "P01_01", 1, 40, "open door", "open", 3, "door", 8),
    ("P01_01_1", "P01_01", 31, 60, "take cup", "take", 0, "cup", 13),
    ("P01_102_0", "P01_102", 5, 24, "wash plate", "wash", 2, "plate", 6),
]  # fmt: skip
EPIC_FPS = 50
EPIC_FRAMES = {"P01_01": 64, "P01_102": 30}
EPIC_SIZE = (72, 128)  # the real frames are 256 x 456, the videos 1080 x 1920


def _timestamp(frame: int) -> str:
    seconds = (frame - 1) / EPIC_FPS
    return f"00:{int(seconds // 60):02d}:{seconds % 60:06.3f}"


def write_epic_annotations(folder: Path, rows: list[tuple] | None = None, split: str = "train") -> Path:
    """``EPIC_100_<split>.csv`` with the 15 real columns, and ``EPIC_100_video_info.csv``."""
    folder.mkdir(parents=True, exist_ok=True)
    with (folder / f"EPIC_100_{split}.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(EPIC_COLUMNS)
        for narration_id, video, start, stop, narration, verb, verb_class, noun, noun_class in rows or EPIC_SEGMENTS:
            writer.writerow([
                narration_id, video.split("_")[0], video, _timestamp(start), _timestamp(start), _timestamp(stop),
                start, stop, narration, verb, verb_class, noun, noun_class, f"['{noun}']", f"[{noun_class}]",
            ])  # fmt: skip
    with (folder / "EPIC_100_video_info.csv").open("w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["video_id", "duration", "fps", "resolution"])
        for video, count in EPIC_FRAMES.items():
            writer.writerow([video, count / EPIC_FPS, EPIC_FPS, "1920x1080"])
    return folder


def epic_frame(number: int) -> np.ndarray:
    """Frame ``number`` (1-based, as EPIC numbers them) of every fixture video."""
    return grey_frame(level_of(number), *EPIC_SIZE, 4 * number)


def make_epic(root: Path, layout: str = "frames") -> Path:
    """EPIC-KITCHENS in one of its layouts: ``frames`` (rgb_frames/<P>/<video>/frame_*.jpg), ``tar``
    (<P>/rgb_frames/<video>.tar) or ``video`` (<P>/videos/<video>.MP4, 50 fps); annotations in
    ``root/epic-kitchens-100-annotations``."""
    for video, count in EPIC_FRAMES.items():
        participant = video.split("_")[0]
        if layout == "video":
            frames = [epic_frame(n) for n in range(1, count + 1)]
            write_video(root / participant / "videos" / f"{video}.MP4", frames, EPIC_FPS, "libx264")
            continue
        folder = root / "rgb_frames" / participant / video
        folder.mkdir(parents=True, exist_ok=True)
        for number in range(1, count + 1):
            cv2.imwrite(str(folder / f"frame_{number:010d}.jpg"), cv2.cvtColor(epic_frame(number), cv2.COLOR_RGB2BGR))
        if layout == "tar":
            archive = root / participant / "rgb_frames" / f"{video}.tar"
            archive.parent.mkdir(parents=True, exist_ok=True)
            with tarfile.open(archive, "w") as tar:
                for path in sorted(folder.iterdir()):
                    tar.add(path, arcname=f"./{path.name}")
    if layout == "tar":
        import shutil

        shutil.rmtree(root / "rgb_frames")
    write_epic_annotations(root / "epic-kitchens-100-annotations")
    return root


# ---------------------------------------------------------------------- LeRobot-format Hub ports
def _vector(names: list[str], key: str = "axes") -> dict:
    return {"dtype": "float32", "shape": (len(names),), "names": {key: names}}


def _scalar(dtype: str) -> dict:
    return {"dtype": dtype, "shape": (1,), "names": None}


def _video(shape: tuple[int, int]) -> dict:
    return {"dtype": "video", "shape": (*shape, 3), "names": ["height", "width", "channels"]}


JOINTS = [f"joint_{i}" for i in range(7)]
POSE = ["x", "y", "z", "roll", "pitch", "yaw"]
DROID_CAMERA = (36, 64)  # the port's frames are 180 x 320
DROID_FEATURES = {  # lerobot/droid_1.0.1, as examples/port_datasets/port_droid.py writes it
    "is_first": _scalar("bool"), "is_last": _scalar("bool"), "is_terminal": _scalar("bool"),
    "language_instruction": _scalar("string"), "language_instruction_2": _scalar("string"),
    "language_instruction_3": _scalar("string"),
    "observation.state.gripper_position": _vector(["gripper"]),
    "observation.state.cartesian_position": _vector(POSE),
    "observation.state.joint_position": _vector(JOINTS),
    "observation.state": _vector([*JOINTS, "gripper"]),
    "observation.images.wrist_left": _video(DROID_CAMERA),
    "observation.images.exterior_1_left": _video(DROID_CAMERA),
    "observation.images.exterior_2_left": _video(DROID_CAMERA),
    "action.gripper_position": _vector(["gripper"]), "action.gripper_velocity": _vector(["gripper"]),
    "action.cartesian_position": _vector(POSE), "action.cartesian_velocity": _vector(POSE),
    "action.joint_position": _vector(JOINTS), "action.joint_velocity": _vector(JOINTS),
    "action.original": _vector([*POSE, "gripper"]), "action": _vector([*JOINTS, "gripper"]),
    "discount": _scalar("float32"), "reward": _scalar("float32"),
    "task_category": _scalar("string"), "building": _scalar("string"), "collector_id": _scalar("string"),
    "date": _scalar("string"),
    "camera_extrinsics.wrist_left": _vector(POSE), "camera_extrinsics.exterior_1_left": _vector(POSE),
    "camera_extrinsics.exterior_2_left": _vector(POSE),
    "is_episode_successful": _scalar("bool"),
}  # fmt: skip
BRIDGE_FEATURES = {  # IPEC-COMMUNITY/bridge_orig_lerobot (names as best known)
    **{f"observation.images.image_{i}": _video((32, 40)) for i in range(4)},
    "observation.state": _vector([*POSE, "pad", "gripper"], "motors"),
    "action": _vector([*POSE, "gripper"], "motors"),
}
OXE_XARM_FEATURES = {  # lerobot/utokyo_xarm_pick_and_place (camera keys from the RLDS names)
    "observation.images.image": _video((32, 32)),
    "observation.images.image2": _video((32, 32)),
    "observation.images.hand_image": _video((32, 32)),
    "observation.state": _vector([f"motor_{i}" for i in range(8)], "motors"),
    "action": _vector([f"motor_{i}" for i in range(7)], "motors"),
}
CALVIN_PORT_FEATURES = {  # a community CALVIN port (key names are a guess)
    "observation.images.rgb_static": _video((40, 40)),
    "observation.images.rgb_gripper": _video((32, 32)),  # SVT-AV1 crashes below 32 px
    "observation.state": _vector([f"robot_obs_{i}" for i in range(15)], "motors"),
    "action": _vector([f"action_{i}" for i in range(7)], "motors"),
}
HUB_SAMPLES = {  # source: (features, fps, robot_type, episode lengths)
    "droid": (DROID_FEATURES, 15, "Franka", [12, 9, 15]),
    "bridge_v2": (BRIDGE_FEATURES, 5, "widowx", [7, 6]),
    "oxe_xarm": (OXE_XARM_FEATURES, 10, "xarm", [8, 5]),
    "calvin": (CALVIN_PORT_FEATURES, 30, "franka", [9]),
}


def hub_value(key: str, feature: dict, episode: int, frame: int) -> object:
    """The fixture's value of a non-camera feature: it encodes episode and frame (strings name them)."""
    if feature["dtype"] == "string":
        return f"{key} of episode {episode}"
    if feature["dtype"] == "bool":
        successful = episode != 1  # episode 1 of every sample is a failure
        return np.array([successful if key == "is_episode_successful" else frame == 0])
    return np.full(feature["shape"], 100 * episode + frame, dtype=feature["dtype"])


def make_lerobot_source(root: Path, source: str, episode_lengths: list[int] | None = None) -> Path:
    """A LeRobotDataset v3 with the feature keys of ``source``'s Hub port; each camera's frames carry the
    frame number as grey level (camera ``k`` adds 40 * k)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    features, fps, robot_type, lengths = HUB_SAMPLES[source]
    dataset = LeRobotDataset.create(
        repo_id=f"fixture/{source}", fps=fps, features=features, root=root, robot_type=robot_type,
        use_videos=True, streaming_encoding=True,
    )  # fmt: skip
    cameras = [k for k, f in features.items() if f["dtype"] == "video"]
    for episode, length in enumerate(episode_lengths or lengths):
        for frame in range(length):
            values = {k: hub_value(k, f, episode, frame) for k, f in features.items() if f["dtype"] != "video"}
            for offset, key in enumerate(cameras):
                height, width = features[key]["shape"][:2]
                values[key] = grey_frame(level_of(frame) + 40 * (offset % 2), height, width)
            dataset.add_frame({**values, "task": f"{source} task {episode}"})
        dataset.save_episode()
    dataset.finalize()
    return root


def downgrade_to_v21(root: Path) -> Path:
    """Mark a fixture dataset as LeRobot v2.1 (as IPEC-COMMUNITY's ports are)."""
    info_path = root / "meta" / "info.json"
    info = json.loads(info_path.read_text())
    info["codebase_version"] = "v2.1"
    info_path.write_text(json.dumps(info))
    return root


# ---------------------------------------------------------------------- CALVIN release format
CALVIN_WINDOWS = [((0, 11), "push the sliding door to the left"), ((6, 19), "lift the red block from the table")]


def calvin_arrays(frame_id: int) -> dict[str, np.ndarray]:
    """One ``episode_XXXXXXX.npz`` of CALVIN: every array of the release, values encoding ``frame_id``."""
    value = float(frame_id)
    return {
        "rgb_static": grey_frame(level_of(frame_id), 200, 200, 4 * frame_id),
        "rgb_gripper": grey_frame(level_of(frame_id), 84, 84),
        "rgb_tactile": np.zeros((160, 120, 6), np.uint8),
        "depth_static": np.ones((200, 200), np.float32),
        "depth_gripper": np.ones((84, 84), np.float32),
        "depth_tactile": np.zeros((160, 120, 2), np.float32),
        "actions": np.full(7, value, np.float64),
        "rel_actions": np.full(7, value / 100, np.float64),
        "robot_obs": np.full(15, value, np.float64),
        "scene_obs": np.full(24, -value, np.float64),
    }


def make_calvin(root: Path, split: str = "training", frames: int = 20) -> Path:
    """``root/task_D_D/<split>/``: npz frames, ep_start_end_ids.npy and lang_annotations/auto_lang_ann.npy."""
    folder = root / "task_D_D" / split
    (folder / "lang_annotations").mkdir(parents=True, exist_ok=True)
    for frame_id in range(frames):
        np.savez_compressed(folder / f"episode_{frame_id:07d}.npz", **calvin_arrays(frame_id))
    np.save(folder / "ep_start_end_ids.npy", np.array([[0, frames - 1]]))
    annotations = {
        "language": {
            "ann": [text for _, text in CALVIN_WINDOWS],
            "task": ["move_slider_left", "lift_red_block_table"],
            "emb": np.zeros((len(CALVIN_WINDOWS), 1, 384), np.float32),
        },
        "info": {"episodes": [], "indx": [window for window, _ in CALVIN_WINDOWS]},
    }
    np.save(folder / "lang_annotations" / "auto_lang_ann.npy", annotations, allow_pickle=True)
    return root / "task_D_D"


# ---------------------------------------------------------------------- in-lab xArm 7
def make_xarm7_lab(root: Path, state_names: list[str] | None = None, episodes: int = 2) -> Path:
    """A recording as ``lerobot-record --robot.type=xarm7`` (joint control, gripper, one D435) writes it."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    from lerobot_ahead.robots.xarm7.xarm7 import EE_KEYS, GRIPPER_KEY, JOINT_KEYS

    state = state_names or [*JOINT_KEYS, *EE_KEYS, GRIPPER_KEY]
    action = [*JOINT_KEYS, GRIPPER_KEY]
    features = {
        "action": {"dtype": "float32", "shape": (len(action),), "names": action},
        "observation.state": {"dtype": "float32", "shape": (len(state),), "names": state},
        "observation.images.front": _video((224, 224)),
    }
    dataset = LeRobotDataset.create(
        repo_id="fixture/xarm7_lab", fps=30, features=features, root=root, robot_type="xarm7", streaming_encoding=True
    )
    for episode in range(episodes):
        for frame in range(4):
            dataset.add_frame({
                "action": np.zeros(len(action), np.float32), "observation.state": np.zeros(len(state), np.float32),
                "observation.images.front": grey_frame(level_of(frame), 224, 224), "task": f"pick the cup {episode}",
            })  # fmt: skip
        dataset.save_episode()
    dataset.finalize()
    return root


# ---------------------------------------------------------------------- running and reading back
def convert(source: str, corpus: Path | str, out_root: Path, output: dict | None = None, **settings) -> Path:
    """Run one conversion of ``corpus`` into ``out_root`` (test defaults: small shards, default codec)."""
    from lerobot_ahead.datasets.converters import OutputSettings, SourceSettings, convert_corpus, make_converter

    converter = make_converter(source, SourceSettings(input=str(corpus), **settings))
    return convert_corpus(
        converter, OutputSettings(repo_id=f"local/{source}", root=str(out_root), **(output or {})), "test"
    )


def read_back(root: Path):
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    return LeRobotDataset(f"local/{root.name}", root=root)


def episode_rows(dataset, episode: int) -> list[dict]:
    """The non-camera columns of ``episode``'s frames, in order (no video decoding), with ``task``."""
    start = int(dataset.meta.episodes[episode]["dataset_from_index"])
    stop = int(dataset.meta.episodes[episode]["dataset_to_index"])
    tasks = {int(i): t for t, i in zip(dataset.meta.tasks.index, dataset.meta.tasks["task_index"], strict=True)}
    rows = [dataset.hf_dataset[i] for i in range(start, stop)]
    return [{**row, "task": tasks[int(row["task_index"])]} for row in rows]


def episode_image(dataset, episode: int, frame: int, key: str = "observation.images.front"):
    """One decoded ``(3, H, W)`` camera frame of ``episode``."""
    return dataset[int(dataset.meta.episodes[episode]["dataset_from_index"]) + frame][key]


def grey_level(image) -> float:
    """The grey level of a read-back ``(3, H, W)`` float image (the median ignores the square)."""
    return float(np.median(image.numpy()) * 255)


def fast_episode(root: Path, episode: int, frames: tuple[int, ...] = (0,)) -> tuple[object, list[np.ndarray]]:
    """``(rows, uint8 frames)`` of an output episode without ``LeRobotDatasetMetadata`` (which takes seconds
    for datasets with DROID's ~30 features): the data parquet rows and the decoded camera frames."""
    import pandas as pd

    from lerobot_ahead.datasets.converters.lerobot_meta import SourceMeta
    from lerobot_ahead.datasets.converters.video_io import iter_segment_frames

    meta = SourceMeta.read(root, "local/test")
    rows = pd.read_parquet(meta.data_file(episode))
    rows = rows[rows["episode_index"] == episode].sort_values("frame_index")
    path, start = meta.video_file(episode, "observation.images.front")
    times = start + rows["timestamp"].to_numpy(np.float64)[list(frames)]
    return rows, list(iter_segment_frames(path, times, 1e-4, f"episode {episode}"))
