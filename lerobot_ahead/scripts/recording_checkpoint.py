"""Durable checkpoints of a recording in progress, so that a killed ``lerobot-ahead-sim-record`` resumes.

LeRobot 0.6's dataset writer keeps its parquet writers (``data/``, ``meta/episodes/``) open and encodes
videos into files it appends to; a file is readable only once the dataset is finalized. A recording
killed without that step (SIGKILL, a session that ends, a machine that stops) leaves files that neither
LeRobot nor ``--resume`` can read. So the recorder finalizes every ``--checkpoint_every`` episodes and
reopens the dataset (``LeRobotDataset.resume``, which starts new files), and remembers the files and the
metadata of that moment (:func:`take_checkpoint`). On resume, whatever was written after the last
checkpoint is removed and the metadata restored (:func:`roll_back`): at most the episodes since then are
recorded again, from the same seeds, and no finished checkpoint is ever touched.
"""

import json
import shutil
from pathlib import Path

# Folders LeRobot writes episode files into; ``images/`` holds only frames of episodes not yet encoded.
EPISODE_FILE_DIRS = ("data", "videos", "meta/episodes")
# Metadata LeRobot rewrites after every episode (episode counts, aggregated statistics).
REWRITTEN_META = ("meta/info.json", "meta/stats.json")


def episode_files(root: Path) -> list[str]:
    """The files of finished episodes under ``root``, relative and sorted."""
    files = []
    for folder in EPISODE_FILE_DIRS:
        base = root / folder
        if base.exists():
            files += [str(p.relative_to(root)) for p in base.rglob("*") if p.is_file()]
    return sorted(files)


def take_checkpoint(root: Path) -> dict:
    """What :func:`roll_back` needs to restore ``root`` as it is now (call right after ``finalize``)."""
    meta = {name: json.loads((root / name).read_text()) for name in REWRITTEN_META if (root / name).exists()}
    return {"files": episode_files(root), "meta": meta}


def roll_back(root: Path, checkpoint: dict) -> list[str]:
    """Remove what was written after ``checkpoint`` and restore its metadata; returns the removed files."""
    keep, present = set(checkpoint["files"]), episode_files(root)
    missing = sorted(keep - set(present))
    if missing:
        raise RuntimeError(
            f"{root}: files of the last checkpoint are missing ({', '.join(missing[:3])}...): the recording "
            "was changed by hand, so it cannot be resumed safely. Record into a new --dataset.root."
        )
    removed = [name for name in present if name not in keep]
    for name in removed:
        (root / name).unlink()
    shutil.rmtree(root / "images", ignore_errors=True)
    for name, content in checkpoint["meta"].items():
        tmp = (root / name).with_suffix(".tmp")
        tmp.write_text(json.dumps(content, indent=4))
        tmp.replace(root / name)
    return removed
