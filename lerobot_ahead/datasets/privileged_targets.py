"""`lerobot-ahead-expose-privileged`: copy a recorded dataset with privileged columns visible to training.

The sim recorder writes simulator ground truth under ``privileged.*`` (object position, velocity,
speed) so that no policy reads it by accident: LeRobot's batch converter keeps only
``observation.*``, ``action``, padding flags and a fixed set of metadata keys (DESIGN.md), so those
columns never reach a policy's ``forward``. A training-only *auxiliary* target (the embedded VLA's
object-localization loss, paper Section 3: the VLA must read where the object is from its patch
tokens) needs one of them there. This tool writes a new dataset in which each requested
``privileged.<name>`` is also stored as ``observation.privileged.<name>``, with LeRobot's own
``modify_features`` (the source is never modified; videos are copied unchanged)::

    lerobot-ahead-expose-privileged --dataset.repo_id=local/static_expert_4scenes \\
        --dataset.root=data/static_expert_4scenes --output.root=data/static_expert_4scenes_aux

A policy that uses such a key must drop it from its input features (``minivla`` does, see
``MiniVLAConfig.object_position_key``): it is a training target, absent at inference. The output is
built in ``<output root>.staging`` and renamed into place at the end; an existing output is left
alone unless ``--overwrite=true``.
"""

import logging
import shutil
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from lerobot_ahead.datasets.motion_errors import MotionEnrichmentError
from lerobot_ahead.datasets.token_cache import (
    OutputDatasetConfig,
    SourceDatasetConfig,
    _replace_atomically,
    load_source,
)

PRIVILEGED_PREFIX = "privileged."
EXPOSED_PREFIX = "observation.privileged."


class ExposePrivilegedError(MotionEnrichmentError, ValueError):
    """Bad input to ``lerobot-ahead-expose-privileged``; the message names the problem and the fix."""


@dataclass
class ExposePrivilegedConfig:
    """Attributes:
    dataset: the recorded source dataset; output: the new one (default repo id ``<source>_aux``).
    keys: the privileged columns to expose (each ``privileged.<name>``).
    overwrite: rebuild an existing output.
    """

    dataset: SourceDatasetConfig = field(default_factory=SourceDatasetConfig)
    output: OutputDatasetConfig = field(default_factory=OutputDatasetConfig)
    keys: list[str] = field(default_factory=lambda: ["privileged.object_position"])
    overwrite: bool = False

    def __post_init__(self) -> None:
        if not self.dataset.repo_id:
            raise ValueError("--dataset.repo_id is required, e.g. --dataset.repo_id=local/static_expert_4scenes")
        if not self.keys:
            raise ValueError("--keys is empty: name at least one privileged column, e.g. privileged.object_position")
        for key in self.keys:
            if not key.startswith(PRIVILEGED_PREFIX):
                raise ValueError(f"--keys: {key!r} is not a privileged column (they start with {PRIVILEGED_PREFIX!r})")
        self.output.repo_id = self.output.repo_id or f"{self.dataset.repo_id}_aux"

    def output_root(self) -> Path:
        from lerobot.utils.constants import HF_LEROBOT_HOME

        return Path(self.output.root) if self.output.root else HF_LEROBOT_HOME / self.output.repo_id


def exposed_key(key: str) -> str:
    """``privileged.object_position`` -> ``observation.privileged.object_position``."""
    return EXPOSED_PREFIX + key.removeprefix(PRIVILEGED_PREFIX)


def expose_privileged(cfg: ExposePrivilegedConfig) -> Path:
    """Write the dataset ``cfg`` describes (or find it) and return its root."""
    from lerobot.datasets.dataset_tools import modify_features

    final = cfg.output_root()
    if final.exists() and not cfg.overwrite:
        logging.info("%s exists: nothing to do (--overwrite=true rebuilds it)", final)
        return final
    dataset = load_source(cfg.dataset)
    if final.resolve() == Path(dataset.root).resolve():
        raise ExposePrivilegedError(f"--output.root={final} is the source dataset itself; choose another folder")
    features = dataset.meta.features
    missing = [key for key in cfg.keys if key not in features]
    if missing:
        present = sorted(k for k in features if k.startswith(PRIVILEGED_PREFIX)) or "none"
        raise ExposePrivilegedError(
            f"{cfg.dataset.repo_id} has no column {missing}; its privileged columns: {present}. Record it with "
            "lerobot-ahead-sim-record (it writes privileged.* ground truth)"
        )
    already = [exposed_key(key) for key in cfg.keys if exposed_key(key) in features]
    if already:
        raise ExposePrivilegedError(f"{cfg.dataset.repo_id} already has {already}: train on it directly")
    columns = dataset.hf_dataset.with_format("numpy")
    added = {}
    for key in cfg.keys:
        values = np.asarray(columns[key], dtype=np.float32).reshape(len(columns), -1)
        if not np.isfinite(values).all():
            raise ExposePrivilegedError(f"{key} holds NaN or inf: re-record the affected episodes")
        info = {"dtype": "float32", "shape": tuple(features[key]["shape"]), "names": features[key].get("names")}
        added[exposed_key(key)] = (values, info)

    staging = final.with_name(f"{final.name}.staging")
    if staging.exists():
        logging.warning("Removing the staging folder %s of an earlier, unfinished run", staging)
        shutil.rmtree(staging)
    staging.mkdir(parents=True)
    try:
        staged = staging / "dataset"
        modify_features(dataset, add_features=added, output_dir=staged, repo_id=cfg.output.repo_id)
        final.parent.mkdir(parents=True, exist_ok=True)
        _replace_atomically(staged, final)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    logging.info("Wrote %s: %s exposed as %s", final, cfg.keys, [exposed_key(key) for key in cfg.keys])
    return final


def main() -> None:
    """Console entry point: LeRobot's draccus parser."""
    from lerobot.configs import parser
    from lerobot.utils.utils import init_logging

    @parser.wrap()
    def expose_main(cfg: ExposePrivilegedConfig) -> Path:
        try:
            return expose_privileged(cfg)
        except MotionEnrichmentError as error:
            raise SystemExit(f"lerobot-ahead-expose-privileged: {type(error).__name__}: {error}") from None

    init_logging()
    expose_main()


if __name__ == "__main__":
    sys.exit(main())
