"""`lerobot-ahead-curriculum-weights`: Stage 3's per-sequence sampling weights, computed once and stored.

Paper: Appendix A, "Training Protocol", Phase 2 (curriculum pretraining): "Stage 3 mixes all sources
with domain-similarity weighting. Each sequence receives a sampling weight that is the product of two
factors: a feature-distance factor (1 to 5 times based on Fréchet distance between the sequence's VLA
features and the deployment distributions of Franka in simulation and xArm 7 in the physical lab) and
a source-type factor (1 for egocentric sources, 3 for fixed-camera robot and simulation sources)."

Input: the stage's merged token cache (``lerobot-edit-dataset --operation.type=merge`` of per-source
token caches, which keeps the sources' episode order), its sources in merge order, each with its
``kind`` (``egocentric`` | ``fixed_camera``) and its episode count (read from the source's
``meta/info.json``, or given as ``episodes``), and the deployment token caches::

    lerobot-ahead-curriculum-weights --config_path=configs/ahead/curriculum_weights_stage3.yaml

Per episode: each frame's patch tokens are averaged over the patches (a ``d``-vector, ``d`` the token
width), the episode's frames give a Gaussian, each deployment dataset a Gaussian over all its frames;
the episode's distance is the Fréchet distance ``d`` (frechet.py, not FID's ``d^2``) to the nearest
deployment Gaussian. Feature factor: by rank percentile over all episodes, 5 for the closest to 1 for
the farthest (:func:`~lerobot_ahead.datasets.frechet.rank_percentile_factors` says why); source
factor: 1 egocentric, 3 fixed camera; ``weight`` = their product, in [1, 15].

The token column can be GBs: it is streamed with pyarrow row batch by row batch through a buffered
stream (a LeRobot data file is often one row group, which pyarrow otherwise reads whole: a 700 MB
tokens file streamed in 170 MB instead of 870 MB, measured). Memory holds one batch, the episodes not
yet complete (LeRobot writes an episode's frames contiguously: one) and a ``d x d`` matrix per
deployment. All token caches must come from one backbone (the fingerprints in their
``meta/lerobot_ahead_token_cache.json``; the merge drops that sidecar, so the merged dataset's own is
checked only when present).

Output: ``meta/lerobot_ahead_sampling_weights.parquet`` of the merged dataset (sampling_weights.py
lists its columns) and a ``.json`` sidecar (command, settings, deployments, fingerprint, mapping,
per-source summary), each written to a temporary file and renamed into place. A rerun with the same
settings finds them and does nothing; other settings are refused unless ``--overwrite=true``.
``lerobot-train`` uses the table through ``--policy.sampling_weights_path``
(configs/ahead/pretrain_stage3.yaml).
"""

import datetime
import json
import logging
import os
import sys
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from lerobot_ahead.datasets.frechet import GaussianAccumulator, Reference, frechet_distance_to, rank_percentile_factors
from lerobot_ahead.datasets.motion_errors import MotionEnrichmentError
from lerobot_ahead.datasets.sampling_weights import (
    COLUMNS,
    SAMPLING_WEIGHTS_FILE,
    SamplingWeightsError,
    info_path,
    read_weights_table,
)
from lerobot_ahead.datasets.token_cache import OBS_VLA_TOKENS, TOKEN_CACHE_INFO_FILE, read_token_cache_info

KINDS = ("egocentric", "fixed_camera")
FORMAT_VERSION = 1


# ----------------------------------------------------------------------------------------------------------------------
# Configuration


@dataclass
class DatasetRef:
    """A local LeRobotDataset: ``repo_id`` and ``root`` (default ``$HF_LEROBOT_HOME/<repo_id>``)."""

    repo_id: str = ""
    root: str | None = None


@dataclass
class SourceConfig:
    """One source of the merged dataset, in merge order: ``kind`` (egocentric | fixed_camera), its token
    cache (``repo_id``/``root``: episode count and fingerprint), or ``episodes`` given explicitly (then
    the dataset need not be here); ``name`` for the table (default ``repo_id``)."""

    repo_id: str = ""
    root: str | None = None
    kind: str = ""
    episodes: int | None = None
    name: str = ""


@dataclass
class CurriculumWeightsConfig:
    """Attributes:
    dataset: the merged token cache to weight; sources: its sources in merge order; deployments: the
        deployment token caches (the paper's Franka simulation and xArm 7 lab data).
    feature_factor_range: (farthest, closest) feature factor, the paper's 1 to 5.
    egocentric_factor, fixed_camera_factor: the source-type factors, the paper's 1 and 3.
    rows_per_batch: rows per pyarrow read (memory: rows x N x d float32).
    output_path: the table (default ``<dataset root>/meta/lerobot_ahead_sampling_weights.parquet``).
    overwrite: recompute existing weights, also ones made with other settings.
    """

    dataset: DatasetRef = field(default_factory=DatasetRef)
    sources: list[SourceConfig] = field(default_factory=list)
    deployments: list[DatasetRef] = field(default_factory=list)
    feature_factor_range: tuple[float, float] = (1.0, 5.0)
    egocentric_factor: float = 1.0
    fixed_camera_factor: float = 3.0
    rows_per_batch: int = 64
    output_path: str | None = None
    overwrite: bool = False

    def __post_init__(self) -> None:
        if not self.dataset.repo_id:
            raise ValueError("--dataset.repo_id is required: the merged token cache, e.g. local/pretrain_stage3_tokens")
        if not self.sources:
            raise ValueError("--sources is required: the merged dataset's sources in merge order, each with a kind")
        if not self.deployments:
            raise ValueError("--deployments is required: one or more deployment token caches")
        for number, source in enumerate(self.sources):
            source.name = source.name or source.repo_id or f"source {number}"
            if source.kind not in KINDS:
                raise ValueError(f"{source.name}: kind={source.kind!r}; use one of {KINDS}")
            if not source.repo_id and source.episodes is None:
                raise ValueError(f"{source.name} needs a repo_id (and root) or an explicit episodes count")
        low, high = self.feature_factor_range
        if not 0 < low <= high:
            raise ValueError(f"--feature_factor_range={self.feature_factor_range} must be (low, high), 0 < low <= high")
        if min(self.egocentric_factor, self.fixed_camera_factor) <= 0:
            raise ValueError("source factors must be > 0")
        if self.rows_per_batch < 1:
            raise ValueError(f"--rows_per_batch={self.rows_per_batch} must be >= 1")

    def source_factor(self, kind: str) -> float:
        return self.egocentric_factor if kind == "egocentric" else self.fixed_camera_factor


# ----------------------------------------------------------------------------------------------------------------------
# Datasets on disk (meta files only: nothing here loads a LeRobotDataset)


def local_root(ref: DatasetRef | SourceConfig) -> Path | None:
    """The dataset's folder if it holds ``meta/info.json``, else None."""
    from lerobot.utils.constants import HF_LEROBOT_HOME

    root = Path(ref.root) if ref.root else HF_LEROBOT_HOME / ref.repo_id
    return root if (root / "meta" / "info.json").is_file() else None


def require_root(ref: DatasetRef, what: str) -> Path:
    root = local_root(ref)
    if root is None:
        raise SamplingWeightsError(
            f"{what} {ref.repo_id} has no meta/info.json at {ref.root or '$HF_LEROBOT_HOME/' + ref.repo_id}: pass "
            "the local folder as root (this command reads local datasets only; download a Hub dataset first)"
        )
    return root


def read_info(root: Path) -> dict[str, Any]:
    return json.loads((root / "meta" / "info.json").read_text())


def episode_lengths(root: Path) -> np.ndarray:
    """Frames per episode, indexed by episode_index, from ``meta/episodes`` (two columns read)."""
    import pyarrow.parquet as pq

    files = sorted((root / "meta" / "episodes").glob("*/*.parquet"))
    if not files:
        raise SamplingWeightsError(f"{root} has no meta/episodes/*/*.parquet: not a LeRobotDataset v3")
    tables = [pq.read_table(path, columns=["episode_index", "length"]) for path in files]
    index = np.concatenate([t.column("episode_index").to_numpy() for t in tables])
    length = np.concatenate([t.column("length").to_numpy() for t in tables])
    if not np.array_equal(np.sort(index), np.arange(len(index))):
        raise SamplingWeightsError(f"{root}: meta/episodes does not hold episodes 0..{len(index) - 1} once each")
    lengths = np.empty(len(index), dtype=np.int64)
    lengths[index] = length
    return lengths


@dataclass(frozen=True)
class TokenLayout:
    fingerprint: str
    num_patches: int
    token_dim: int


def require_token_cache(root: Path, what: str, fix: str):
    """The token-cache sidecar of the dataset at ``root``, or an error naming ``what`` and the ``fix``."""
    info = read_token_cache_info(root)
    if info is None:
        raise SamplingWeightsError(f"{what} at {root} is no token cache (no {TOKEN_CACHE_INFO_FILE}): {fix}")
    return info


def check_fingerprints(cfg: CurriculumWeightsConfig, root: Path, deployment_roots: list[Path]) -> TokenLayout:
    """One backbone for all token caches (merged dataset if it has a sidecar, local sources, deployments)."""
    found: dict[str, Any] = {}
    merged = read_token_cache_info(root)
    if merged is not None:
        found[f"dataset {cfg.dataset.repo_id}"] = merged
    for source in cfg.sources:
        source_root = local_root(source) if source.repo_id else None
        if source_root is None:
            logging.warning("source %s is not here: its fingerprint is not checked", source.name)
            continue
        what = f"source {source.name}"
        found[what] = require_token_cache(
            source_root, what, "give the token caches that were merged (lerobot-ahead-cache-tokens outputs)"
        )
    for ref, deployment_root in zip(cfg.deployments, deployment_roots, strict=True):
        what = f"deployment {ref.repo_id}"
        found[what] = require_token_cache(
            deployment_root, what, "cache its tokens with lerobot-ahead-cache-tokens and the training backbone first"
        )
    fingerprints = {what: info.fingerprint for what, info in found.items()}
    if len(set(fingerprints.values())) > 1:
        listing = "; ".join(f"{what}: {fp}" for what, fp in fingerprints.items())
        raise SamplingWeightsError(
            f"the token caches come from different backbones (fingerprints {listing}): re-cache them with one "
            "backbone (lerobot-ahead-cache-tokens --backbone.path=<the training backbone>)"
        )
    first = next(iter(found.values()))
    return TokenLayout(first.fingerprint, first.num_patches, first.token_dim)


def source_offsets(cfg: CurriculumWeightsConfig, lengths: np.ndarray) -> list[tuple[SourceConfig, int, int]]:
    """``(source, first episode, episode count)`` in merge order; the counts must sum to the merged total,
    and a local source's episode lengths must match its slice of the merged dataset (merge order)."""
    spans, offset = [], 0
    for source in cfg.sources:
        source_root = local_root(source) if source.repo_id else None
        if source.episodes is None and source_root is None:
            raise SamplingWeightsError(
                f"source {source.name}: no meta/info.json at {source.root or '$HF_LEROBOT_HOME/' + source.repo_id} "
                "to read its episode count from; pass its root or episodes=<count>"
            )
        count = int(source.episodes if source.episodes is not None else read_info(source_root)["total_episodes"])
        if source_root is not None and offset + count <= len(lengths):
            own = episode_lengths(source_root)
            if len(own) != count or not np.array_equal(own, lengths[offset : offset + count]):
                raise SamplingWeightsError(
                    f"source {source.name}'s episode lengths differ from episodes {offset}..{offset + count - 1} of "
                    f"{cfg.dataset.repo_id}: list the sources in the order they were merged"
                )
        spans.append((source, offset, count))
        offset += count
    if offset != len(lengths):
        listing = ", ".join(f"{s.name}: {n}" for s, _, n in spans)
        raise SamplingWeightsError(
            f"the sources hold {offset} episodes ({listing}) but {cfg.dataset.repo_id} has {len(lengths)}: list every "
            "merged source once, in merge order (or fix an explicit episodes count)"
        )
    return spans


# ----------------------------------------------------------------------------------------------------------------------
# Streaming the tokens


def iter_pooled_frames(root: Path, layout: TokenLayout, rows_per_batch: int) -> Iterator[tuple[np.ndarray, np.ndarray]]:
    """``(episode_index (n,), pooled tokens (n, d))`` per row batch of the data files, in file order."""
    import pyarrow.parquet as pq
    from tqdm import tqdm

    files = sorted((root / "data").glob("*/*.parquet"))
    if not files:
        raise SamplingWeightsError(f"no data files under {root / 'data'}")
    width = layout.num_patches * layout.token_dim
    total = sum(pq.ParquetFile(path).metadata.num_rows for path in files)
    with tqdm(total=total, desc=f"Pooling tokens of {root.name}", unit="frame") as progress:
        for path in files:
            data = pq.ParquetFile(path, buffer_size=1 << 22, pre_buffer=False)  # reads pages, not a row group
            if OBS_VLA_TOKENS not in data.schema_arrow.names:
                raise SamplingWeightsError(f"{path} has no {OBS_VLA_TOKENS}: cache the tokens first")
            for batch in data.iter_batches(batch_size=rows_per_batch, columns=["episode_index", OBS_VLA_TOKENS]):
                values = batch.column(OBS_VLA_TOKENS).flatten().to_numpy(zero_copy_only=False)
                if values.size != batch.num_rows * width:
                    raise SamplingWeightsError(
                        f"{path}: {OBS_VLA_TOKENS} rows are not {layout.num_patches} x {layout.token_dim} values "
                        "(tokens of another backbone?)"
                    )
                pooled = values.reshape(batch.num_rows, layout.num_patches, layout.token_dim).mean(1)
                yield batch.column("episode_index").to_numpy(), pooled
                progress.update(batch.num_rows)


def deployment_reference(root: Path, layout: TokenLayout, rows_per_batch: int) -> Reference:
    """The Gaussian of all pooled frames of a deployment dataset."""
    accumulator = GaussianAccumulator(layout.token_dim)
    for _, pooled in iter_pooled_frames(root, layout, rows_per_batch):
        accumulator.update(pooled)
    return Reference.of(accumulator.gaussian())


def episode_distances(
    root: Path, lengths: np.ndarray, layout: TokenLayout, references: list[Reference], rows_per_batch: int
) -> tuple[np.ndarray, np.ndarray]:
    """Per episode: Fréchet distance to the nearest reference and that reference's index. An episode is
    scored as soon as its ``length`` frames (meta/episodes) have been read, then forgotten."""
    distance = np.full(len(lengths), np.nan)
    nearest = np.full(len(lengths), -1, dtype=np.int64)
    pending: dict[int, list[np.ndarray]] = {}
    seen = np.zeros(len(lengths), dtype=np.int64)
    for episodes, pooled in iter_pooled_frames(root, layout, rows_per_batch):
        starts = np.flatnonzero(np.r_[True, episodes[1:] != episodes[:-1]])
        for start, stop in zip(starts, np.r_[starts[1:], len(episodes)], strict=True):
            e = int(episodes[start])
            if not 0 <= e < len(lengths):
                raise SamplingWeightsError(f"{root}: the data files hold episode {e}, meta/episodes does not")
            pending.setdefault(e, []).append(pooled[start:stop])
            seen[e] += stop - start
            if seen[e] > lengths[e]:
                raise SamplingWeightsError(f"{root}: episode {e} has more frames than meta/episodes ({lengths[e]})")
            if seen[e] == lengths[e]:
                frames = np.concatenate(pending.pop(e))
                scores = [frechet_distance_to(frames, reference) for reference in references]
                nearest[e] = int(np.argmin(scores))
                distance[e] = scores[nearest[e]]
    incomplete = np.flatnonzero(seen != lengths)
    if len(incomplete):
        raise SamplingWeightsError(
            f"{root}: {len(incomplete)} episodes (first: {int(incomplete[0])}) have fewer frames in the data files "
            "than meta/episodes says: the dataset is incomplete"
        )
    return distance, nearest


# ----------------------------------------------------------------------------------------------------------------------
# The table and its sidecar


def build_table(cfg: CurriculumWeightsConfig, spans, lengths, distance, nearest):
    import pandas as pd

    low, high = cfg.feature_factor_range
    kind = np.empty(len(lengths), dtype=object)
    source = np.empty(len(lengths), dtype=object)
    for span_source, first, count in spans:
        kind[first : first + count], source[first : first + count] = span_source.kind, span_source.name
    feature_factor = rank_percentile_factors(distance, low, high)
    source_factor = np.array([cfg.source_factor(k) for k in kind], dtype=np.float64)
    names = [ref.repo_id for ref in cfg.deployments]
    columns = {
        "episode_index": np.arange(len(lengths), dtype=np.int64),
        "source": source.astype(str),
        "kind": kind.astype(str),
        "length": lengths.astype(np.int64),
        "frechet_distance": distance,
        "nearest_deployment": np.array([names[i] for i in nearest]),
        "feature_factor": feature_factor,
        "source_factor": source_factor,
        "weight": feature_factor * source_factor,
    }
    return pd.DataFrame({name: columns[name] for name in COLUMNS})


def summary(table) -> dict[str, Any]:
    """Per source: episodes, frames, mean factors, share of the draws; and the effective batch fraction
    ``E[r]^2 / E[r^2]`` of the importance weights under LeRobot's uniform frame sampling."""
    weight, length = table["weight"].to_numpy(), table["length"].to_numpy()
    per_source = {}
    for name, rows in table.groupby("source", sort=False):
        per_source[str(name)] = {
            "kind": str(rows["kind"].iloc[0]),
            "episodes": len(rows),
            "frames": int(rows["length"].sum()),
            "mean_feature_factor": round(float(rows["feature_factor"].mean()), 4),
            "mean_weight": round(float(rows["weight"].mean()), 4),
            "share_uniform_frames": round(float(rows["length"].sum() / length.sum()), 4),
            "share_weighted_episodes": round(float(rows["weight"].sum() / weight.sum()), 4),
        }
    effective = {}
    for label, r in (("normalize_length", weight / length), ("per_frame", weight)):
        effective[label] = round(float((length * r).sum() ** 2 / (length.sum() * (length * r**2).sum())), 4)
    return {"sources": per_source, "effective_batch_fraction": effective}


def settings(cfg: CurriculumWeightsConfig, root: Path, deployment_roots: list[Path], layout: TokenLayout) -> dict:
    """What the weights depend on: a rerun with equal settings skips, other settings need --overwrite."""
    value = {
        "dataset": {"repo_id": cfg.dataset.repo_id, "root": str(root.resolve())},
        "sources": [
            {"name": s.name, "repo_id": s.repo_id, "kind": s.kind, "episodes": s.episodes} for s in cfg.sources
        ],
        "deployments": [
            {"repo_id": ref.repo_id, "root": str(path.resolve())}
            for ref, path in zip(cfg.deployments, deployment_roots, strict=True)
        ],
        "fingerprint": layout.fingerprint,
        "mapping": {
            "features": f"observation.vla_tokens averaged over the {layout.num_patches} patches ({layout.token_dim}-d)",
            "distance": "Fréchet (2-Wasserstein) distance d between Gaussians, to the nearest deployment",
            "feature_factor": "rank percentile: high - (high - low) * (rank - 1) / (n - 1), rank 1 = closest",
            "feature_factor_range": list(cfg.feature_factor_range),
            "source_factors": {"egocentric": cfg.egocentric_factor, "fixed_camera": cfg.fixed_camera_factor},
            "weight": "feature_factor * source_factor",
        },
    }
    return json.loads(json.dumps(value))  # tuples -> lists, as read back


def _write_atomically(path: Path, write) -> None:
    temporary = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        write(temporary)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)


def existing_weights(path: Path, wanted: dict, overwrite: bool) -> bool:
    """True if ``path`` already holds weights with these settings (skip); raise if it holds others."""
    sidecar = info_path(path)
    if overwrite or not (path.is_file() and sidecar.is_file()):
        return False
    have = json.loads(sidecar.read_text()).get("settings")
    if have != wanted:
        changed = sorted(k for k in wanted if (have or {}).get(k) != wanted[k])
        raise SamplingWeightsError(
            f"{path} holds sampling weights made with other settings ({', '.join(changed)} differ; see {sidecar}): "
            "pass --overwrite=true to recompute them"
        )
    read_weights_table(path)  # a readable table, or a clear error
    return True


def compute_weights(cfg: CurriculumWeightsConfig, command: str | None = None) -> Path:
    """Write (or find) the weights table of ``cfg.dataset`` and return its path."""
    root = require_root(cfg.dataset, "dataset")
    deployment_roots = [require_root(ref, "deployment") for ref in cfg.deployments]
    layout = check_fingerprints(cfg, root, deployment_roots)
    shape = read_info(root)["features"].get(OBS_VLA_TOKENS, {}).get("shape")
    if shape != [layout.num_patches * layout.token_dim]:
        raise SamplingWeightsError(
            f"{cfg.dataset.repo_id} has {OBS_VLA_TOKENS} of shape {shape}, the token caches "
            f"{layout.num_patches} x {layout.token_dim}: merge token caches of this backbone"
        )
    lengths = episode_lengths(root)
    spans = source_offsets(cfg, lengths)
    path = Path(cfg.output_path) if cfg.output_path else root / SAMPLING_WEIGHTS_FILE
    wanted = settings(cfg, root, deployment_roots, layout)
    if existing_weights(path, wanted, cfg.overwrite):
        logging.info("%s already holds these sampling weights: nothing to do (--overwrite=true recomputes)", path)
        return path
    references = [deployment_reference(r, layout, cfg.rows_per_batch) for r in deployment_roots]
    distance, nearest = episode_distances(root, lengths, layout, references, cfg.rows_per_batch)
    table = build_table(cfg, spans, lengths, distance, nearest)
    sidecar = {
        "format_version": FORMAT_VERSION,
        "command": command,
        "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
        "settings": wanted,
        "deployment_frames": [int(r.gaussian.count) for r in references],
        "summary": summary(table),
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    info_path(path).unlink(missing_ok=True)  # the sidecar marks a finished table: none until the new one is in place
    _write_atomically(path, lambda p: table.to_parquet(p, index=False))
    _write_atomically(info_path(path), lambda p: p.write_text(json.dumps(sidecar, indent=2) + "\n"))
    logging.info(
        "Wrote %s: %d episodes, weights %.2f..%.2f; %s",
        path, len(table), table["weight"].min(), table["weight"].max(), json.dumps(sidecar["summary"]),
    )  # fmt: skip
    return path


def main() -> None:
    """Console entry point: LeRobot's draccus parser (``--config_path=...yaml`` works too)."""
    from lerobot.configs import parser
    from lerobot.utils.utils import init_logging

    @parser.wrap()
    def weights_main(cfg: CurriculumWeightsConfig) -> Path:
        try:
            return compute_weights(cfg, command=" ".join(["lerobot-ahead-curriculum-weights", *sys.argv[1:]]))
        except (SamplingWeightsError, MotionEnrichmentError) as error:
            raise SystemExit(f"lerobot-ahead-curriculum-weights: {type(error).__name__}: {error}") from None

    init_logging()
    weights_main()


if __name__ == "__main__":
    main()
