"""The frozen VLA behind one interface (paper Section 3), with one adapter per VLA family."""

from lerobot_ahead.backbones.interface import (
    BackboneError,
    BackboneReference,
    FrozenVLABackbone,
    InstructionEmbedding,
    PatchGrid,
)

__all__ = ["BackboneError", "BackboneReference", "FrozenVLABackbone", "InstructionEmbedding", "PatchGrid"]
