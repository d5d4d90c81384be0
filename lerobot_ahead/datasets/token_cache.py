"""`lerobot-ahead-cache-tokens`: a LeRobotDataset plus the frozen VLA's patch tokens, as a new dataset.

Paper: Appendix A, "Training Protocol", Phase 1 (video encoding, one-time): the frozen encoder
``phi`` encodes every frame of the corpus into patch tokens ``v_i = phi(o_i)`` once, before any
training. The world model trains on those tokens, never on pixels, so nothing is lost by encoding
them ahead of time, and a lot is gained: a training sample needs a window of frames (history plus
the future targets, up to eleven), and decoding that many video frames per sample is what dominates
CPU training (~47 ms a sample with pyav, DESIGN.md). One pass, front to back through each episode's
video, costs each frame one decode and one encoder forward, instead of one per training epoch and
window it falls in::

    lerobot-ahead-cache-tokens --dataset.repo_id=local/dyn_conveyor --dataset.root=data/dyn_conveyor \\
        --backbone.path=checkpoints/minivla_static --output.root=data/dyn_conveyor_tokens

The output keeps every feature of the source (state, action, ``observation.motion.*``,
``privileged.*``, tasks) and adds :data:`OBS_VLA_TOKENS`, float32 of flat shape ``(N * d,)`` (``N``
patches row-major over the backbone's grid, ``d`` the token width: N-D features break LeRobot's
aggregation and stats, so the policy reshapes), with its dataset stats in ``meta/stats.json``. By
default (``--drop_videos=true``) the output has no video features: ``observation_delta_indices``
applies to every ``observation.*`` key, so a camera left in would still be decoded for every frame
of every window. ``meta/lerobot_ahead_token_cache.json`` (:class:`TokenCacheInfo`) records which
backbone wrote the tokens (adapter, path, revision and :func:`backbone_fingerprint` of its weights)
so that a policy refuses tokens of another backbone (:meth:`TokenCacheInfo.check_fingerprint`).

The output is built in ``<output root>.staging`` and renamed into place at the end: the output
folder either does not exist or holds a finished cache. A rerun with the same backbone finds it and
skips (``--overwrite=true`` rebuilds it); another backbone's cache there is an error.

Limits: the per-episode stats in ``meta/episodes`` are those of the source (a ``(N * d,)`` row per
stat and episode would make that table huge), so LeRobot's ``delete_episodes`` / ``split_dataset``
drop the tokens' stats: cache the edited source instead. The output keeps the source's data-file
layout. The tokens are written to it in batches of rows straight from their memory map
(:func:`write_token_dataset`), not through LeRobot's ``modify_features``, which turns a whole data
file's new column into Python lists: 18839 conveyor frames of 196 x 128 tokens needed 16-20 GB there.
"""

import dataclasses
import datetime
import hashlib
import json
import logging
import os
import shutil
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lerobot_ahead.backbones.interface import BackboneError, FrozenVLABackbone
from lerobot_ahead.datasets.motion_errors import MotionEnrichmentError
from lerobot_ahead.datasets.motion_features import MOTION_METADATA_FILE

OBS_VLA_TOKENS = "observation.vla_tokens"
TOKEN_CACHE_INFO_FILE = "meta/lerobot_ahead_token_cache.json"
WEIGHTS_FILE = "model.safetensors"
FORMAT_VERSION = 1


class TokenCacheError(MotionEnrichmentError, ValueError):
    """Bad input to the token cache; the message names the problem and the fix."""


class TokenCacheMismatchError(TokenCacheError):
    """A token cache was written with another backbone (or camera, or source) than the one asked for."""


# ----------------------------------------------------------------------------------------------------------------------
# Configuration


@dataclass
class SourceDatasetConfig:
    """The dataset to encode: ``repo_id`` (required), a local ``root`` (else the local LeRobot cache
    ``$HF_LEROBOT_HOME/<repo_id>``, else a Hub download), and a Hub ``revision``."""

    repo_id: str = ""
    root: str | None = None
    revision: str | None = None


@dataclass
class OutputDatasetConfig:
    """The new dataset: ``repo_id`` (default ``<source repo_id>_tokens``) and ``root`` (default
    ``$HF_LEROBOT_HOME/<repo_id>``)."""

    repo_id: str = ""
    root: str | None = None


@dataclass
class BackboneConfig:
    """The frozen VLA: ``path`` (local checkpoint folder or Hub repo id), ``adapter`` (its family, see
    :data:`ADAPTERS`) and a Hub ``revision``."""

    path: str = ""
    adapter: str = "minivla"
    revision: str | None = None


@dataclass
class CacheTokensConfig:
    """Attributes:
    dataset: the source dataset; output: the new one; backbone: the frozen VLA whose tokens to cache.
    camera: the video feature to encode (its frames must already be the backbone's input size).
    batch_size: frames per encoder forward.
    drop_videos: leave every video feature out of the output (the tokens replace them).
    overwrite: rebuild an existing output, also one written with another backbone.
    device: where the encoder runs (default: where the adapter put it, CPU for minivla).
    tolerance_s: how far a video frame may be from the time LeRobot expects it (LeRobot's default).
    decoder_threads: video decoder threads (0: FFmpeg chooses).
    """

    dataset: SourceDatasetConfig = field(default_factory=SourceDatasetConfig)
    output: OutputDatasetConfig = field(default_factory=OutputDatasetConfig)
    backbone: BackboneConfig = field(default_factory=BackboneConfig)
    camera: str = "observation.images.front"
    batch_size: int = 64
    drop_videos: bool = True
    overwrite: bool = False
    device: str | None = None
    tolerance_s: float = 1e-4
    decoder_threads: int = 1

    def __post_init__(self) -> None:
        if not self.dataset.repo_id:
            raise ValueError("--dataset.repo_id is required, e.g. --dataset.repo_id=local/dyn_conveyor")
        if not self.backbone.path:
            raise ValueError("--backbone.path is required: a local checkpoint folder or a Hub repo id")
        if self.batch_size < 1:
            raise ValueError(f"--batch_size={self.batch_size} must be >= 1")
        self.output.repo_id = self.output.repo_id or f"{self.dataset.repo_id}_tokens"

    def output_root(self) -> Path:
        from lerobot.utils.constants import HF_LEROBOT_HOME

        return Path(self.output.root) if self.output.root else HF_LEROBOT_HOME / self.output.repo_id


# ----------------------------------------------------------------------------------------------------------------------
# Backbones and their fingerprint


def _load_minivla(path: str, revision: str | None) -> FrozenVLABackbone:
    from lerobot_ahead.backbones.minivla_adapter import MiniVLABackbone

    return MiniVLABackbone.from_pretrained(path, revision=revision)


def _load_minivla_stem(path: str, revision: str | None) -> FrozenVLABackbone:
    from lerobot_ahead.backbones.minivla_adapter import MiniVLAStemBackbone

    return MiniVLAStemBackbone.from_pretrained(path, revision=revision)


ADAPTERS: dict[str, Callable[[str, str | None], FrozenVLABackbone]] = {
    "minivla": _load_minivla,
    "minivla_stem": _load_minivla_stem,
}


def check_adapter(adapter: str) -> None:
    if adapter not in ADAPTERS:
        raise TokenCacheError(f"--backbone.adapter={adapter!r} is not supported; use one of {sorted(ADAPTERS)}")


def load_backbone(cfg: BackboneConfig) -> FrozenVLABackbone:
    """The frozen backbone ``cfg`` names; :class:`BackboneError` from the adapter for a bad checkpoint."""
    check_adapter(cfg.adapter)
    return ADAPTERS[cfg.adapter](cfg.path, cfg.revision)


def _weights_file(path: str | Path, revision: str | None) -> Path:
    local = Path(path)
    if local.is_dir():
        weights = local / WEIGHTS_FILE
        if not weights.is_file():
            raise TokenCacheError(f"{local} has no {WEIGHTS_FILE}: point at a folder written by save_pretrained")
        return weights
    if local.exists():
        raise TokenCacheError(f"{local} is a file; give the checkpoint folder that holds {WEIGHTS_FILE}")
    from huggingface_hub import hf_hub_download

    try:
        return Path(hf_hub_download(str(path), WEIGHTS_FILE, revision=revision))
    except Exception as error:
        raise TokenCacheError(
            f"no {WEIGHTS_FILE} for {path!r} (revision {revision}): not a local folder, and the Hub (or the local HF "
            f"cache, offline) has none ({type(error).__name__}: {error})"
        ) from error


def backbone_fingerprint(path: str | Path, revision: str | None = None) -> str:
    """First 16 hex digits of the sha256 of the checkpoint's ``model.safetensors`` (local folder or Hub id)."""
    digest = hashlib.sha256()
    with _weights_file(path, revision).open("rb") as weights:
        while chunk := weights.read(1 << 22):
            digest.update(chunk)
    return digest.hexdigest()[:16]


# ----------------------------------------------------------------------------------------------------------------------
# The sidecar


@dataclass(frozen=True)
class TokenCacheInfo:
    """What ``meta/lerobot_ahead_token_cache.json`` says about the tokens of a cached dataset."""

    feature_key: str
    adapter: str
    backbone_path: str
    backbone_revision: str | None
    fingerprint: str
    grid_rows: int
    grid_cols: int
    patch_size: int
    image_size: tuple[int, int]
    token_dim: int
    camera: str
    source_repo_id: str
    source_root: str | None
    extra: dict[str, Any] = field(default_factory=dict, compare=False)  # frames, episodes, command, ...

    @property
    def num_patches(self) -> int:
        return self.grid_rows * self.grid_cols

    @property
    def token_shape(self) -> tuple[int, int]:
        """``(N, d)``: what the flat ``(N * d,)`` feature reshapes to."""
        return self.num_patches, self.token_dim

    def check_fingerprint(self, fingerprint: str, backbone: str = "the policy's backbone") -> None:
        """Raise :class:`TokenCacheMismatchError` unless ``fingerprint`` is the one these tokens came from."""
        if fingerprint != self.fingerprint:
            raise TokenCacheMismatchError(
                f"the dataset's {self.feature_key} were encoded by {self.adapter} backbone {self.backbone_path} "
                f"(fingerprint {self.fingerprint}), not by {backbone} (fingerprint {fingerprint}). Re-run "
                f"lerobot-ahead-cache-tokens with --backbone.path=<that backbone>, or use the matching backbone."
            )

    def to_json(self) -> dict[str, Any]:
        return {
            "format_version": FORMAT_VERSION,
            "feature_key": self.feature_key,
            "backbone": {
                "adapter": self.adapter,
                "path": self.backbone_path,
                "revision": self.backbone_revision,
                "fingerprint": self.fingerprint,
            },
            "grid": {
                "rows": self.grid_rows,
                "cols": self.grid_cols,
                "patch_size": self.patch_size,
                "image_size": list(self.image_size),
            },
            "token_dim": self.token_dim,
            "layout": "flat (N * d,) float32, N patches row-major over the grid",
            "camera": self.camera,
            "source": {"repo_id": self.source_repo_id, "root": self.source_root},
            **self.extra,
        }

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "TokenCacheInfo":
        known = {"format_version", "feature_key", "backbone", "grid", "token_dim", "layout", "camera", "source"}
        backbone, grid, source = data["backbone"], data["grid"], data["source"]
        return cls(
            feature_key=data["feature_key"],
            adapter=backbone["adapter"],
            backbone_path=backbone["path"],
            backbone_revision=backbone["revision"],
            fingerprint=backbone["fingerprint"],
            grid_rows=int(grid["rows"]),
            grid_cols=int(grid["cols"]),
            patch_size=int(grid["patch_size"]),
            image_size=(int(grid["image_size"][0]), int(grid["image_size"][1])),
            token_dim=int(data["token_dim"]),
            camera=data["camera"],
            source_repo_id=source["repo_id"],
            source_root=source["root"],
            extra={k: v for k, v in data.items() if k not in known},
        )


def read_token_cache_info(root: str | Path) -> TokenCacheInfo | None:
    """The token-cache sidecar of the dataset at ``root``; None if it is no token cache."""
    path = Path(root) / TOKEN_CACHE_INFO_FILE
    if not path.is_file():
        return None
    try:
        return TokenCacheInfo.from_json(json.loads(path.read_text()))
    except (ValueError, KeyError, TypeError, IndexError) as error:
        raise TokenCacheError(
            f"{path} is not a valid token-cache sidecar ({type(error).__name__}: {error}); rebuild the cache with "
            "lerobot-ahead-cache-tokens --overwrite=true"
        ) from error


# ----------------------------------------------------------------------------------------------------------------------
# Checks


def load_source(cfg: SourceDatasetConfig) -> Any:
    """The source ``LeRobotDataset``, with its files local; errors say what to pass instead."""
    from lerobot.datasets.lerobot_dataset import LeRobotDataset
    from lerobot.utils.constants import HF_LEROBOT_HOME

    if cfg.root is not None and not (Path(cfg.root) / "meta" / "info.json").is_file():
        raise TokenCacheError(
            f"no LeRobotDataset at --dataset.root={cfg.root} (meta/info.json is missing). Pass the folder that holds "
            f"meta/info.json, or leave --dataset.root out to load --dataset.repo_id={cfg.repo_id} from "
            f"{HF_LEROBOT_HOME} or the Hugging Face Hub."
        )
    where = cfg.root or f"{HF_LEROBOT_HOME / cfg.repo_id} nor from the Hub"
    try:
        return LeRobotDataset(cfg.repo_id, root=cfg.root, revision=cfg.revision, download_videos=True)
    except Exception as error:
        raise TokenCacheError(
            f"could not load --dataset.repo_id={cfg.repo_id} from {where} ({type(error).__name__}: {error}). Check "
            "the repo id (and `hf auth login` for a private dataset), or pass --dataset.root=<local folder holding "
            "meta/info.json>."
        ) from error


def check_camera(meta: Any, camera: str) -> tuple[int, int]:
    """The ``(height, width)`` of ``camera``'s frames; :class:`TokenCacheError` if it is no video feature."""
    if OBS_VLA_TOKENS in meta.features:
        raise TokenCacheError(
            f"{meta.repo_id} at {meta.root} already has {OBS_VLA_TOKENS} (a token cache?); cache the original "
            "dataset instead"
        )
    feature = meta.features.get(camera)
    if feature is None:
        raise TokenCacheError(
            f"--camera={camera} is not a feature of {meta.repo_id} at {meta.root}; its cameras are "
            f"{meta.camera_keys or 'none'} (pass one of them as --camera)"
        )
    if feature["dtype"] != "video":
        raise TokenCacheError(
            f"--camera={camera} of {meta.repo_id} is stored as {feature['dtype']!r}, not video: convert it with "
            f"`lerobot-edit-dataset --repo_id={meta.repo_id} --operation.type=convert_image_to_video` first "
            f"(video cameras: {meta.video_keys or 'none'})"
        )
    names = list(feature.get("names") or ["height", "width", "channels"])
    shape = dict(zip(names, feature["shape"], strict=False))
    if "height" in shape and "width" in shape:
        return int(shape["height"]), int(shape["width"])
    return int(feature["shape"][0]), int(feature["shape"][1])


def check_image_size(frame_size: tuple[int, int], backbone: FrozenVLABackbone, cfg: CacheTokensConfig) -> None:
    expected = tuple(backbone.grid.image_size)
    if tuple(frame_size) != expected:
        raise TokenCacheError(
            f"--camera={cfg.camera} frames are {frame_size[0]}x{frame_size[1]} but backbone {cfg.backbone.path} "
            f"encodes {expected[0]}x{expected[1]} images. Record at {expected[0]}x{expected[1]} (the env's "
            "--env.image_size), pick a camera of that size, or use a backbone trained at the camera's size."
        )
    if expected[0] != expected[1]:
        raise TokenCacheError(f"backbone {cfg.backbone.path} has a non-square input {expected}; not supported yet")


def _settings_mismatch(info: TokenCacheInfo, wanted: TokenCacheInfo) -> list[str]:
    checks = [
        ("backbone fingerprint", info.fingerprint, wanted.fingerprint),
        ("camera", info.camera, wanted.camera),
        ("source dataset", info.source_repo_id, wanted.source_repo_id),
    ]
    return [f"{what} {have} (asked: {want})" for what, have, want in checks if have != want]


def check_existing_output(root: Path, wanted: TokenCacheInfo, overwrite: bool) -> bool:
    """True if ``root`` already holds this very cache (skip); raise if it holds something else."""
    if not root.exists():
        return False
    info = read_token_cache_info(root)
    if info is None:
        if root.is_dir() and not any(root.iterdir()):
            return False
        raise TokenCacheError(
            f"--output.root={root} exists but is no token cache (no {TOKEN_CACHE_INFO_FILE}); this tool never "
            "replaces it. Choose another --output.root, or delete that folder yourself."
        )
    if overwrite:
        return False
    mismatch = _settings_mismatch(info, wanted)
    if mismatch:
        raise TokenCacheMismatchError(
            f"--output.root={root} holds a token cache written by {info.adapter} backbone {info.backbone_path} with "
            f"other settings: {'; '.join(mismatch)}. Pass --overwrite=true to rebuild it, or another --output.root."
        )
    return True


# ----------------------------------------------------------------------------------------------------------------------
# Encoding


@torch.no_grad()
def encode_frames(backbone: FrozenVLABackbone, frames: np.ndarray, device: torch.device) -> np.ndarray:
    """uint8 ``(B, H, W, 3)`` RGB -> flat float32 tokens ``(B, N * d)``, as the policy computes them online."""
    images = torch.from_numpy(frames).to(device).permute(0, 3, 1, 2).to(torch.float32) / 255  # LeRobot's [0, 1]
    tokens = backbone.encode_patches(backbone.preprocess_images(images))
    expected = (len(frames), backbone.grid.num_patches, backbone.token_dim)
    if tuple(tokens.shape) != expected:
        raise TokenCacheError(f"the backbone returned tokens of shape {tuple(tokens.shape)}, expected {expected}")
    return tokens.reshape(len(frames), -1).to(torch.float32).cpu().numpy()


def _row_layout(root: Path) -> Any:
    """``index, episode_index, frame_index, timestamp`` of every frame, in the row order of the data files
    that :func:`write_token_dataset` follows (it takes the new column's values in that order)."""
    import pandas as pd
    from lerobot.datasets.utils import DATA_DIR

    columns = ["index", "episode_index", "frame_index", "timestamp"]
    files = sorted((root / DATA_DIR).glob("*/*.parquet"))
    if not files:
        raise TokenCacheError(f"no data files under {root / DATA_DIR}: the source dataset is incomplete")
    rows = pd.concat([pd.read_parquet(path, columns=columns) for path in files], ignore_index=True)
    rows["row"] = np.arange(len(rows))
    return rows


def _encode_dataset(
    dataset: Any, backbone: FrozenVLABackbone, cfg: CacheTokensConfig, tokens_path: Path
) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Every frame's tokens in a memory map at ``tokens_path`` (rows as :func:`_row_layout`), and their stats."""
    from lerobot.datasets.compute_stats import aggregate_stats
    from tqdm import tqdm

    from lerobot_ahead.datasets.motion_features import motion_episode_stats
    from lerobot_ahead.datasets.motion_video import VideoSegment, iter_segment_frames

    meta, root = dataset.meta, Path(dataset.root)
    rows = _row_layout(root)
    if len(rows) != meta.total_frames:
        raise TokenCacheError(
            f"{root}: the data files hold {len(rows)} frames, meta/info.json says {meta.total_frames}"
        )
    width = backbone.grid.num_patches * backbone.token_dim
    tokens = np.lib.format.open_memmap(tokens_path, mode="w+", dtype=np.float32, shape=(len(rows), width))
    device = torch.device(cfg.device) if cfg.device else next(backbone.parameters()).device
    side = backbone.grid.image_size[0]
    by_episode = {int(e): group.sort_values("frame_index") for e, group in rows.groupby("episode_index")}
    video_columns = [f"videos/{cfg.camera}/{name}" for name in ("from_timestamp", "to_timestamp")]
    episodes = meta.episodes.select_columns(["episode_index", *video_columns])
    stats: dict[str, np.ndarray] | None = None
    encoded = 0
    progress = tqdm(episodes, desc=f"Encoding {cfg.camera}", unit="episode", total=meta.total_episodes)
    for episode in progress:
        index = int(episode["episode_index"])
        if index not in by_episode:
            raise TokenCacheError(f"{root}: episode {index} is in meta/episodes but has no frames in the data files")
        group = by_episode[index]
        from_ts = float(episode[f"videos/{cfg.camera}/from_timestamp"])
        segment = VideoSegment(
            episode_index=index,
            video_key=cfg.camera,
            path=root / meta.get_video_file_path(index, cfg.camera),
            from_timestamp=from_ts,
            to_timestamp=float(episode[f"videos/{cfg.camera}/to_timestamp"]),
            frame_times=from_ts + group["timestamp"].to_numpy(np.float64),
        )
        targets = group["row"].to_numpy()
        batch: list[np.ndarray] = []
        done = 0
        for frame in iter_segment_frames(segment, side, cfg.tolerance_s, cfg.decoder_threads):
            batch.append(frame)
            if len(batch) == cfg.batch_size:
                tokens[targets[done : done + len(batch)]] = encode_frames(backbone, np.stack(batch), device)
                done, batch = done + len(batch), []
        if batch:
            tokens[targets[done : done + len(batch)]] = encode_frames(backbone, np.stack(batch), device)
        episode_stats = motion_episode_stats(tokens[targets])
        stats = episode_stats if stats is None else aggregate_stats([{"t": stats}, {"t": episode_stats}])["t"]
        encoded += len(targets)
        progress.set_postfix(frames=encoded)
    tokens.flush()
    if stats is None:
        raise TokenCacheError(f"{meta.repo_id} at {root} holds no episodes: there is nothing to encode")
    return tokens, stats


TOKEN_ROWS_PER_BATCH = 256  # ~25 MB of 196 x 128 float32 tokens per written batch


def write_token_dataset(
    dataset: Any,
    tokens: np.ndarray,
    info: dict[str, Any],
    removed: list[str],
    output_dir: Path,
    repo_id: str,
    rows_per_batch: int = TOKEN_ROWS_PER_BATCH,
) -> None:
    """``dataset`` with the column :data:`OBS_VLA_TOKENS` = ``tokens`` (rows as :func:`_row_layout`) added
    and the features ``removed`` dropped, as a LeRobotDataset v3 at ``output_dir``.

    What LeRobot's ``modify_features`` writes (the same data-file layout, episodes metadata, tasks and
    stats copied, the kept videos copied), but each data file is streamed in batches of
    ``rows_per_batch`` rows with the tokens as an Arrow fixed-size list built from the memory map: the
    memory use is one batch, not one data file as Python lists.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.dataset_tools import _copy_episodes_metadata_and_stats, _copy_videos
    from lerobot.datasets.feature_utils import get_hf_features_from_features
    from lerobot.datasets.utils import DATA_DIR

    meta, root = dataset.meta, Path(dataset.root)
    if len(tokens) != meta.total_frames:
        raise TokenCacheError(f"{root}: the data files hold {meta.total_frames} frames, {len(tokens)} were encoded")
    if meta.image_keys:
        raise TokenCacheError(
            f"{root} stores images in its data files ({', '.join(meta.image_keys)}); the token cache reads "
            "video datasets only: record with --dataset.video=true or convert the images to videos first"
        )
    features = {key: value for key, value in meta.features.items() if key not in removed}
    features[OBS_VLA_TOKENS] = info
    kept_videos = [key for key in meta.video_keys if key not in removed]
    new_meta = LeRobotDatasetMetadata.create(
        repo_id=repo_id, fps=meta.fps, features=features, robot_type=meta.robot_type, root=output_dir,
        use_videos=bool(kept_videos),
    )  # fmt: skip
    schema = get_hf_features_from_features(new_meta.features).arrow_schema
    source_columns = [name for name in schema.names if name != OBS_VLA_TOKENS]
    width = int(tokens.shape[1])
    row = 0
    for source in sorted((root / DATA_DIR).glob("*/*.parquet")):
        target = output_dir / source.relative_to(root)
        target.parent.mkdir(parents=True, exist_ok=True)
        with pq.ParquetWriter(target, schema=schema, compression="snappy", use_dictionary=True) as writer:
            for batch in pq.ParquetFile(source).iter_batches(batch_size=rows_per_batch, columns=source_columns):
                values = pa.array(np.ascontiguousarray(tokens[row : row + batch.num_rows]).reshape(-1))
                table = pa.Table.from_batches([batch]).append_column(
                    OBS_VLA_TOKENS, pa.FixedSizeListArray.from_arrays(values, width)
                )
                writer.write_table(table.select(schema.names).cast(schema))
                row += batch.num_rows
    _copy_episodes_metadata_and_stats(dataset, new_meta)
    if kept_videos:
        _copy_videos(dataset, new_meta, exclude_keys=removed)


def _folder_size_mb(root: Path) -> float:
    return sum(p.stat().st_size for p in root.rglob("*") if p.is_file()) / 2**20


def _replace_atomically(staged: Path, final: Path) -> None:
    """Move ``staged`` to ``final``; an older ``final`` is renamed aside first and deleted after."""
    aside = None
    if final.exists():
        aside = final.with_name(f"{final.name}.replaced-{os.getpid()}")
        final.rename(aside)
    staged.rename(final)
    if aside is not None:
        shutil.rmtree(aside, ignore_errors=True)


def cache_tokens(cfg: CacheTokensConfig, command: str | None = None) -> Path:
    """Write (or find) the token cache ``cfg`` describes and return its root.

    ``command``: the command line to record in the sidecar.
    """
    from lerobot.datasets.io_utils import load_stats, write_stats

    began = time.perf_counter()
    check_adapter(cfg.backbone.adapter)  # before any slow work
    final = cfg.output_root()
    dataset = load_source(cfg.dataset)
    source_root = Path(dataset.root).resolve()
    if final.resolve() == source_root:
        raise TokenCacheError(f"--output.root={final} is the source dataset itself; choose another --output.root")
    frame_size = check_camera(dataset.meta, cfg.camera)
    backbone = load_backbone(cfg.backbone)
    if cfg.device:
        backbone.to(cfg.device)
    check_image_size(frame_size, backbone, cfg)
    grid = backbone.grid
    wanted = TokenCacheInfo(
        feature_key=OBS_VLA_TOKENS,
        adapter=cfg.backbone.adapter,
        backbone_path=str(cfg.backbone.path),
        backbone_revision=cfg.backbone.revision,
        fingerprint=backbone_fingerprint(cfg.backbone.path, cfg.backbone.revision),
        grid_rows=grid.rows,
        grid_cols=grid.cols,
        patch_size=grid.patch_size,
        image_size=(int(grid.image_size[0]), int(grid.image_size[1])),
        token_dim=backbone.token_dim,
        camera=cfg.camera,
        source_repo_id=cfg.dataset.repo_id,
        source_root=str(source_root),
    )
    if check_existing_output(final, wanted, cfg.overwrite):
        logging.info(
            "%s already holds the tokens of %s (fingerprint %s) for %s: nothing to do (--overwrite=true rebuilds it)",
            final, cfg.backbone.path, wanted.fingerprint, cfg.camera,
        )  # fmt: skip
        return final

    staging = final.with_name(f"{final.name}.staging")  # next to the output: the final rename is atomic
    if staging.exists():
        logging.warning("Removing the staging folder %s of an earlier, unfinished run", staging)
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    try:
        tokens, stats = _encode_dataset(dataset, backbone, cfg, staging / "tokens.npy")
        width = tokens.shape[1]
        staged = staging / "dataset"
        info = {"dtype": "float32", "shape": (width,), "names": None}
        removed = list(dataset.meta.video_keys) if cfg.drop_videos else []
        write_token_dataset(dataset, tokens, info, removed, staged, cfg.output.repo_id)
        del tokens
        all_stats = load_stats(staged) or {}
        all_stats[OBS_VLA_TOKENS] = stats  # the per-episode stats stay the source's (module docstring)
        write_stats(all_stats, staged)
        extra = {
            "videos_dropped": removed,
            "frames": int(dataset.meta.total_frames),
            "episodes": int(dataset.meta.total_episodes),
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "command": command,
        }
        sidecar = dataclasses.replace(wanted, extra=extra)
        (staged / TOKEN_CACHE_INFO_FILE).write_text(json.dumps(sidecar.to_json(), indent=2) + "\n")
        motion_metadata = Path(dataset.root) / MOTION_METADATA_FILE  # which estimator made the motion features
        if motion_metadata.is_file():
            shutil.copy2(motion_metadata, staged / MOTION_METADATA_FILE)
        final.parent.mkdir(parents=True, exist_ok=True)
        _replace_atomically(staged, final)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    seconds = time.perf_counter() - began
    frames = dataset.meta.total_frames
    logging.info(
        "Wrote %s: %d episodes, %d frames of %s as %s (%d x %d float32 a frame) in %.1f s (%.1f frames/s); "
        "videos dropped: %s; %.1f MB",
        final, dataset.meta.total_episodes, frames, cfg.camera, OBS_VLA_TOKENS, grid.num_patches, backbone.token_dim,
        seconds, frames / seconds, removed or "none", _folder_size_mb(final),
    )  # fmt: skip
    return final


def main() -> None:
    """Console entry point: LeRobot's draccus parser (``--config_path=...yaml`` works too)."""
    from lerobot.configs import parser
    from lerobot.utils.utils import init_logging

    @parser.wrap()
    def cache_main(cfg: CacheTokensConfig) -> Path:
        try:
            return cache_tokens(cfg, command=" ".join(["lerobot-ahead-cache-tokens", *sys.argv[1:]]))
        except (MotionEnrichmentError, BackboneError) as error:
            raise SystemExit(f"lerobot-ahead-cache-tokens: {type(error).__name__}: {error}") from None

    init_logging()
    cache_main()


if __name__ == "__main__":
    main()
