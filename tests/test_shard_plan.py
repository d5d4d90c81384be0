"""The motion-enrichment plan locates each episode's metadata row in the files that exist (shard_plan.py)."""

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from lerobot.datasets.lerobot_dataset import LeRobotDataset
from lerobot.utils.constants import OBS_STATE

from lerobot_ahead.datasets.shard_plan import episode_meta_files, episodes_table


@pytest.fixture
def merged_like(tmp_path):
    """Three episodes in one ``meta/episodes`` file whose ``file_index`` columns name other files, as a
    LeRobot merge of sources with several episode files writes them."""
    root = tmp_path / "data"
    dataset = LeRobotDataset.create(
        "local/plan", fps=10, root=root, features={OBS_STATE: {"dtype": "float32", "shape": (2,), "names": None}}
    )
    for _episode in range(3):
        for _ in range(4):
            dataset.add_frame({OBS_STATE: np.zeros(2, np.float32), "task": "pick"})
        dataset.save_episode()
    dataset.finalize()
    (path,) = sorted((root / "meta" / "episodes").glob("*/*.parquet"))
    table = pq.read_table(path)
    stale = pa.array([0, 1, 2], type=table.schema.field("meta/episodes/file_index").type)
    table = table.set_column(
        table.schema.get_field_index("meta/episodes/file_index"), "meta/episodes/file_index", stale
    )
    pq.write_table(table, path)
    return root, path.relative_to(root).as_posix()


def test_meta_files_come_from_the_files_not_the_stale_columns(merged_like):
    root, relative = merged_like
    assert episode_meta_files(root, np.array([2, 0, 1])) == [relative] * 3
    meta = LeRobotDataset("local/plan", root=root).meta
    assert list(episodes_table(meta)["meta_file"]) == [relative] * 3


def test_an_episode_without_a_metadata_row_is_named(merged_like):
    root, _ = merged_like
    with pytest.raises(FileNotFoundError, match=r"no row for episode\(s\) \[7\].*re-merge"):
        episode_meta_files(root, np.array([0, 7]))
