"""`lerobot-ahead-convert-corpus`: one source of the paper's data table -> one LeRobotDataset v3.

Paper Appendix A, "Training Protocol" (Table "pretraining-data"). Examples::

    lerobot-ahead-convert-corpus --source=ssv2 --input=/data/ssv2 --split=train,validation \\
        --output_repo_id=<user>/ahead_ssv2 --output_root=data/ahead_ssv2
    lerobot-ahead-convert-corpus --source=epic_kitchens --input=/data/EPIC-KITCHENS \\
        --annotations=/data/epic-kitchens-100-annotations --output_repo_id=<user>/ahead_epic --fps=30
    lerobot-ahead-convert-corpus --source=droid --input=lerobot/droid_1.0.1 --output_repo_id=<user>/ahead_droid
    lerobot-ahead-convert-corpus --source=calvin --input=/data/calvin/task_ABC_D --output_repo_id=<user>/ahead_calvin
    lerobot-ahead-convert-corpus --source=xarm7_lab --input=data/xarm7_lab   # validation (and card) only

An interrupted run resumes when rerun with the same flags; the output folder appears complete at the
end or not at all. ``--push_to_hub=true`` uploads the result with its card. Then enrich it, Phase 1:
``lerobot-ahead-enrich-motion ... --ego_motion=true`` for egocentric sources (printed at the end).
"""

# No `from __future__ import annotations`: LeRobot's draccus parser reads the config class from the
# real annotation of the wrapped function.
import json
import logging
import sys
from dataclasses import dataclass
from pathlib import Path

from lerobot_ahead.datasets.converters.base import SourceSettings
from lerobot_ahead.datasets.converters.cards import push_kwargs, render_card
from lerobot_ahead.datasets.converters.errors import CorpusConversionError
from lerobot_ahead.datasets.converters.pipeline import OutputSettings, convert_corpus
from lerobot_ahead.datasets.converters.registry import make_converter
from lerobot_ahead.datasets.converters.sources import CONVERTIBLE, SOURCES
from lerobot_ahead.datasets.converters.xarm7_lab import validate_xarm7_lab


@dataclass
class ConvertCorpusConfig:
    """Attributes (source side, see ``SourceSettings``; output side, see ``OutputSettings``):
    source: ssv2 | epic_kitchens | droid | bridge_v2 | calvin | oxe_xarm | xarm7_lab (validation only).
    input: corpus folder, or Hub repo id / local LeRobotDataset folder for the LeRobot-format sources.
    output_repo_id / output_root: the new dataset (root default ``$HF_LEROBOT_HOME/<repo_id>``).
    max_episodes / sample_seed: convert the first N episodes, or N drawn uniformly with the seed.
    fps: output frame rate (default: the source's; EPIC 30). split: train | validation | train,validation.
    annotations: SSv2 labels folder / EPIC annotations folder. camera: a LeRobot source's camera key.
    camera_name: output camera name (``observation.images.front``). image_size: 224 (0: source size).
    source_fps: EPIC frame folders without EPIC_100_video_info.csv. min_frames: shorter episodes are skipped.
    success_only: DROID: successful episodes only. revision: Hub revision of the source.
    episodes_per_shard, vcodec, on_error (fail | skip), staging_dir, keep_staging: see OutputSettings.
    push_to_hub / private: upload the result (with its card) to ``output_repo_id``.
    write_card: xarm7_lab: write the card as README.md into the validated dataset.
    """

    source: str = ""
    input: str = ""
    output_repo_id: str = ""
    output_root: str | None = None
    max_episodes: int | None = None
    sample_seed: int | None = None
    fps: int | None = None
    split: str = "train"
    annotations: str | None = None
    camera: str | None = None
    camera_name: str = "front"
    image_size: int = 224
    source_fps: float | None = None
    min_frames: int = 3
    success_only: bool = True
    revision: str | None = None
    episodes_per_shard: int = 200
    vcodec: str = "libsvtav1"
    on_error: str = "fail"
    staging_dir: str | None = None
    keep_staging: bool = False
    push_to_hub: bool = False
    private: bool = False
    write_card: bool = False

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise ValueError(f"--source={self.source!r}; use one of {', '.join(SOURCES)}")
        if self.image_size < 0:
            raise ValueError(f"--image_size={self.image_size} must be >= 0 (0 keeps the source resolution)")
        if self.min_frames < 1:
            raise ValueError(f"--min_frames={self.min_frames} must be >= 1")
        self.output_repo_id = self.output_repo_id or f"local/ahead_{self.source}"

    def source_settings(self) -> SourceSettings:
        return SourceSettings(
            input=self.input, split=self.split, annotations=self.annotations, camera=self.camera,
            camera_name=self.camera_name, image_size=self.image_size, fps=self.fps, source_fps=self.source_fps,
            min_frames=self.min_frames, success_only=self.success_only, revision=self.revision,
        )  # fmt: skip

    def output_settings(self) -> OutputSettings:
        return OutputSettings(
            repo_id=self.output_repo_id, root=self.output_root, max_episodes=self.max_episodes,
            sample_seed=self.sample_seed, episodes_per_shard=self.episodes_per_shard, vcodec=self.vcodec,
            on_error=self.on_error, staging_dir=self.staging_dir, keep_staging=self.keep_staging,
        )  # fmt: skip


def validate_lab(cfg: ConvertCorpusConfig, command: str) -> Path:
    """``--source=xarm7_lab``: check the recording's features; with ``--write_card`` add its card."""
    root = Path(cfg.input)
    problems, warnings, info = validate_xarm7_lab(root)
    for warning in warnings:
        logging.warning("%s: %s", root, warning)
    if problems:
        raise CorpusConversionError(f"{root} is not an xArm 7 lab recording as expected:\n- " + "\n- ".join(problems))
    enrich = (
        f"lerobot-ahead-enrich-motion --dataset.repo_id={cfg.output_repo_id} --dataset.root={root} "
        f"--output.root={root}_motion {SOURCES['xarm7_lab'].enrich_motion_flags()}"
    )
    logging.info(
        "%s is ready: %d episodes, cameras %s. Next, Phase 1: %s", root, info["episodes"], info["cameras"], enrich
    )
    if cfg.write_card:
        metadata = {
            "repo_id": cfg.output_repo_id, "command": command, "enrich_motion_command": enrich,
            "episodes_written": info["episodes"], "frames_written": info["frames"], "skipped": [],
            "settings": {"input": str(root), "camera_name": info["cameras"][0].rsplit(".", 1)[-1]},
            "provenance": {"source_camera": info["cameras"][0]},
        }  # fmt: skip
        (root / "README.md").write_text(render_card(SOURCES["xarm7_lab"], root, metadata))
    return root


def push(cfg: ConvertCorpusConfig, root: Path) -> None:
    """Upload the converted dataset; the card goes through LeRobot's card template (:func:`push_kwargs`)."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset

    dataset = LeRobotDataset(cfg.output_repo_id, root=root)
    dataset.push_to_hub(private=cfg.private, **push_kwargs((root / "README.md").read_text()))


def run(cfg: ConvertCorpusConfig) -> Path:
    """Convert (or, for xarm7_lab, validate) as ``cfg`` says; returns the dataset folder."""
    command = "lerobot-ahead-convert-corpus " + " ".join(sys.argv[1:])
    if cfg.source not in CONVERTIBLE:
        root = validate_lab(cfg, command)
    else:
        converter = make_converter(cfg.source, cfg.source_settings())
        root = convert_corpus(converter, cfg.output_settings(), command)
        print(json.loads((root / "meta" / "ahead_source.json").read_text())["enrich_motion_command"])
    if cfg.push_to_hub:
        push(cfg, root)
    return root


def main() -> None:
    """Console entry point: LeRobot's draccus parser (``--config_path=...yaml`` works too)."""
    from lerobot.configs import parser
    from lerobot.utils.utils import init_logging

    @parser.wrap()
    def convert_main(cfg: ConvertCorpusConfig) -> Path:
        return run(cfg)

    init_logging()
    try:
        convert_main()
    except CorpusConversionError as error:
        logging.error("%s: %s", type(error).__name__, error)
        sys.exit(1)


if __name__ == "__main__":
    main()
