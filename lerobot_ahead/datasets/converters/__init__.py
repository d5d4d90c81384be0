"""Converters of the paper's pretraining corpora into LeRobotDatasets v3 (Appendix A, "Training
Protocol", Table "pretraining-data"), ready for ``lerobot-ahead-enrich-motion`` (Phase 1).

- :mod:`.sources`: the data table (licenses, citations, egocentric flag, Hub repo ids, cameras);
- :mod:`.ssv2`, :mod:`.epic_kitchens`, :mod:`.calvin`: readers of the corpora's own layouts;
- :mod:`.lerobot_source`: DROID, Bridge V2, CALVIN ports and the OXE xArm subset from LeRobot format;
- :mod:`.xarm7_lab`: the feature check of the in-lab xArm 7 recordings (enriched as they are);
- :mod:`.pipeline`, :mod:`.shards`: selection, resumable staging shards, atomic publication;
- :mod:`.cards`: ``datasets_cards/*.md`` filled in, and their ``push_to_hub`` arguments;
- :mod:`.cli`: the ``lerobot-ahead-convert-corpus`` command.
"""

from lerobot_ahead.datasets.converters.base import CorpusConverter, EpisodeSpec, SourceSettings
from lerobot_ahead.datasets.converters.errors import (
    CorpusConversionError,
    EpisodeReadError,
    InvalidSourceError,
    MissingColumnError,
    MissingInputError,
    OutputExistsError,
    StagingMismatchError,
)
from lerobot_ahead.datasets.converters.pipeline import METADATA_FILE, OutputSettings, convert_corpus
from lerobot_ahead.datasets.converters.registry import make_converter
from lerobot_ahead.datasets.converters.sources import CONVERTIBLE, SOURCES, SourceInfo, source_info
from lerobot_ahead.datasets.converters.xarm7_lab import validate_xarm7_lab

__all__ = [
    "CONVERTIBLE",
    "METADATA_FILE",
    "SOURCES",
    "CorpusConversionError",
    "CorpusConverter",
    "EpisodeReadError",
    "EpisodeSpec",
    "InvalidSourceError",
    "MissingColumnError",
    "MissingInputError",
    "OutputExistsError",
    "OutputSettings",
    "SourceInfo",
    "SourceSettings",
    "StagingMismatchError",
    "convert_corpus",
    "make_converter",
    "source_info",
    "validate_xarm7_lab",
]
