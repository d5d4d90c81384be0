"""Which converter reads which source (paper Appendix A, data table); CALVIN picks by input layout."""

from __future__ import annotations

from pathlib import Path

from lerobot_ahead.datasets.converters.base import CorpusConverter, SourceSettings
from lerobot_ahead.datasets.converters.calvin import CalvinConverter, is_calvin_folder
from lerobot_ahead.datasets.converters.epic_kitchens import EpicKitchensConverter
from lerobot_ahead.datasets.converters.lerobot_source import (
    BridgeV2Converter,
    CalvinHubConverter,
    DroidConverter,
    OxeXarmConverter,
)
from lerobot_ahead.datasets.converters.sources import CONVERTIBLE
from lerobot_ahead.datasets.converters.ssv2 import SSv2Converter

CONVERTERS: dict[str, type[CorpusConverter]] = {
    "ssv2": SSv2Converter,
    "epic_kitchens": EpicKitchensConverter,
    "droid": DroidConverter,
    "bridge_v2": BridgeV2Converter,
    "calvin": CalvinHubConverter,
    "oxe_xarm": OxeXarmConverter,
}


def make_converter(source: str, settings: SourceSettings) -> CorpusConverter:
    """The converter of ``source``: CALVIN's release folder (npz files) or its LeRobot port by ``input``."""
    if source not in CONVERTERS:
        raise ValueError(f"--source={source!r} cannot be converted; use one of {', '.join(CONVERTIBLE)}")
    if source == "calvin" and settings.input and is_calvin_folder(Path(settings.input)):
        return CalvinConverter(settings)
    return CONVERTERS[source](settings)
