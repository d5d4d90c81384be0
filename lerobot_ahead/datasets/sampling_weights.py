"""The stored curriculum sampling weights of a training dataset, as the policy reads them.

Paper: Appendix A, "Training Protocol", Phase 2: in Stage 3 "each sequence receives a sampling weight
that is the product of two factors", a feature-distance factor (1-5) and a source-type factor (1
egocentric, 3 fixed camera). ``lerobot-ahead-curriculum-weights`` (curriculum_weights.py) computes
them once and stores one row per episode in ``meta/lerobot_ahead_sampling_weights.parquet`` of the
merged dataset (columns :data:`COLUMNS`), with a JSON sidecar of the same name (how they were made).

How a weight becomes a sampling probability: LeRobot 0.6.1's ``lerobot-train`` always draws frames
uniformly (its ``EpisodeAwareSampler`` takes no weights and there is no hook to replace it; its
``sample_weighting`` config only knows ``rabc`` and ``uniform``). The policy therefore
importance-weights each sample's loss instead (:class:`EpisodeWeights`, ``AheadConfig``'s
``sampling_weights_*`` fields); see ``AheadWorldModel.world_model_losses`` for what that is equivalent to.
"""

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from torch import Tensor

SAMPLING_WEIGHTS_FILE = "meta/lerobot_ahead_sampling_weights.parquet"
COMMAND = "lerobot-ahead-curriculum-weights"
COLUMNS = (
    "episode_index",
    "source",
    "kind",
    "length",
    "frechet_distance",
    "nearest_deployment",
    "feature_factor",
    "source_factor",
    "weight",
)


class SamplingWeightsError(ValueError):
    """Missing, stale or malformed sampling weights; the message names the command that fixes it."""


def info_path(weights_path: str | Path) -> Path:
    """The JSON sidecar next to a weights table (same name, ``.json``)."""
    return Path(weights_path).with_suffix(".json")


def resolve_weights_path(path: str | Path, dataset_root: str | Path | None) -> Path:
    """An absolute ``path`` as is; a relative one inside the training dataset's root (the weights belong
    to that dataset: ``meta/lerobot_ahead_sampling_weights.parquet`` is where the command writes them)."""
    path = Path(path)
    if path.is_absolute():
        return path
    if dataset_root is None:
        raise SamplingWeightsError(
            f"--policy.sampling_weights_path={path} is relative to the training dataset's root, which is unknown "
            "here (no dataset metadata): pass an absolute path"
        )
    return Path(dataset_root) / path


def read_weights_table(path: str | Path):
    """The weights table at ``path`` as a pandas DataFrame sorted by episode; clear errors otherwise."""
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise SamplingWeightsError(
            f"no sampling weights at {path}: compute them once with `{COMMAND} --dataset.repo_id=<training "
            f"dataset> --dataset.root=<its root> ...` (docs/corpora.md, 'Curriculum and weighting'), or train "
            "uniformly with --policy.sampling_weights_path=null"
        )
    table = pd.read_parquet(path)
    missing = [c for c in COLUMNS if c not in table.columns]
    if missing:
        raise SamplingWeightsError(f"{path} lacks the columns {missing}: rewrite it with `{COMMAND} --overwrite=true`")
    return table.sort_values("episode_index", kind="stable").reset_index(drop=True)


class EpisodeWeights:
    """Per-sample importance weight ``r_e`` of a frame of episode ``e``, looked up by ``episode_index``.

    ``r_e = weight_e / length_e`` with ``normalize_length`` (the paper's unit is the sequence: episode
    ``e`` drawn with probability proportional to ``weight_e`` whatever its length), else ``weight_e``
    (frames drawn with probability proportional to ``weight_e``). The scale of ``r`` is irrelevant: the
    loss normalizes each batch's weights to mean 1.
    """

    def __init__(self, importance: Tensor, source: str = "") -> None:
        self.importance = importance  # (E,) float32, CPU
        self.source = source
        self._on_device = importance

    @classmethod
    def load(cls, path: str | Path, lengths: Sequence[int] | None = None, normalize_length: bool = True):
        """Read ``path``; with ``lengths`` (the training dataset's per-episode frame counts) check that the
        table covers exactly that dataset's episodes 0..E-1 with those lengths."""
        table = read_weights_table(path)
        episodes = table["episode_index"].to_numpy()
        if not np.array_equal(episodes, np.arange(len(table))):
            raise SamplingWeightsError(
                f"{path}: episode_index is not 0..{len(table) - 1} without gaps; rewrite it with "
                f"`{COMMAND} --overwrite=true`"
            )
        table_lengths = table["length"].to_numpy()
        if lengths is not None:
            lengths = np.asarray(lengths)
            if len(lengths) != len(table) or not np.array_equal(lengths, table_lengths):
                raise SamplingWeightsError(
                    f"{path} holds weights for {len(table)} episodes ({int(table_lengths.sum())} frames) but the "
                    f"training dataset has {len(lengths)} episodes ({int(lengths.sum())} frames), or other lengths: "
                    f"they were computed for another dataset. Recompute them with `{COMMAND} --overwrite=true` on "
                    "this dataset."
                )
        weight = table["weight"].to_numpy(np.float64)
        if not (np.isfinite(weight).all() and (weight > 0).all() and (table_lengths > 0).all()):
            raise SamplingWeightsError(f"{path}: weights must be finite and > 0 (rewrite it with `{COMMAND}`)")
        importance = weight / table_lengths if normalize_length else weight
        return cls(torch.as_tensor(importance, dtype=torch.float32), str(path))

    def __len__(self) -> int:
        return len(self.importance)

    def __call__(self, episode_index: Tensor) -> Tensor:
        """``(B,)`` importance weights for the batch's ``episode_index (B,)``, on its device."""
        index = episode_index.reshape(-1).long()
        if len(index) and (int(index.min()) < 0 or int(index.max()) >= len(self)):
            raise SamplingWeightsError(
                f"the batch has episode {int(index.max())} but the sampling weights {self.source} cover episodes "
                f"0..{len(self) - 1}: recompute them for this dataset with `{COMMAND} --overwrite=true`"
            )
        if self._on_device.device != index.device:
            self._on_device = self.importance.to(index.device)
        return self._on_device[index]
