"""`lerobot-ahead-expose-privileged`: privileged ground truth copied under observation.* for training targets."""

import numpy as np
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_ahead.datasets.privileged_targets import (
    ExposePrivilegedConfig,
    ExposePrivilegedError,
    expose_privileged,
    exposed_key,
)
from lerobot_ahead.datasets.token_cache import OutputDatasetConfig, SourceDatasetConfig

POSITION = "privileged.object_position"


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    root = tmp_path_factory.mktemp("source") / "source"
    vector = {"dtype": "float32", "names": None}
    features = {
        OBS_STATE: {**vector, "shape": (4,)},
        ACTION: {**vector, "shape": (3,)},
        POSITION: {**vector, "shape": (3,)},
    }
    dataset = LeRobotDataset.create("local/tiny", fps=10, features=features, root=root, use_videos=False)
    rng = np.random.default_rng(0)
    for episode in range(2):
        for _ in range(4):
            dataset.add_frame({key: rng.standard_normal(f["shape"]).astype(np.float32) for key, f in features.items()}
                              | {"task": f"task {episode}"})  # fmt: skip
        dataset.save_episode()
    dataset.finalize()
    return root


def config(source, output, **overrides) -> ExposePrivilegedConfig:
    return ExposePrivilegedConfig(
        dataset=SourceDatasetConfig(repo_id="local/tiny", root=str(source)),
        output=OutputDatasetConfig(root=str(output)),
        **overrides,
    )


def test_exposed_column_equals_the_privileged_one_and_source_is_untouched(source, tmp_path):
    before = (source / "meta" / "info.json").read_text()
    out = expose_privileged(config(source, tmp_path / "aux"))
    dataset = LeRobotDataset("local/tiny_aux", root=out)
    key = exposed_key(POSITION)
    assert key == "observation.privileged.object_position" and key in dataset.meta.features
    columns = dataset.hf_dataset.with_format("numpy")[:]
    np.testing.assert_array_equal(np.stack(columns[key]), np.stack(columns[POSITION]))
    assert dataset[5][key].shape == (3,)
    assert (source / "meta" / "info.json").read_text() == before
    assert not (tmp_path / "aux.staging").exists()
    assert expose_privileged(config(source, tmp_path / "aux")) == out  # finished output: left alone


def test_bad_input_is_named(source, tmp_path):
    with pytest.raises(ExposePrivilegedError, match="no column"):
        expose_privileged(config(source, tmp_path / "x", keys=["privileged.object_velocity"]))
    with pytest.raises(ExposePrivilegedError, match="source dataset itself"):
        expose_privileged(config(source, source, overwrite=True))
    with pytest.raises(ValueError, match="not a privileged column"):
        config(source, tmp_path / "y", keys=["observation.state"])
    assert not (tmp_path / "x").exists()
