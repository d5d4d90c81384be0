"""What AHEAD needs from the frozen VLA it wraps, behind one small interface.

Paper: Section 3 "Problem Statement" and Section 4 (AHEAD never trains the VLA; it needs a vision
encoder ``phi`` giving N patch tokens, a language encoder giving instruction embeddings ``e_l``, and
an action decoder ``pi`` that maps a token grid plus the instruction, and proprioception where the VLA
uses it, to an action chunk). One adapter per VLA family implements :class:`FrozenVLABackbone`.

Everything behind the interface is frozen: eval mode, no gradients, never in an optimizer, never
overwritten by a wrapper's ``load_state_dict``. A wrapper saves the backbone by
:class:`BackboneReference` (Hub repo id or local path plus revision), never by copying its weights.

Splice identity (tested for every adapter): ``decode_actions(encode_patches(x), ...)`` equals the
unwrapped VLA's own action for the same observation, bit for bit on CPU.
"""

from __future__ import annotations

import abc
from dataclasses import dataclass

import torch
from torch import nn


class BackboneError(ValueError):
    """Bad input to a frozen backbone; the message names the problem and the fix."""


@dataclass(frozen=True)
class PatchGrid:
    """The VLA's patch-token grid: ``rows x cols`` patches of ``patch_size`` pixels over ``image_size``."""

    rows: int
    cols: int
    patch_size: int
    image_size: tuple[int, int]  # (height, width) the encoder consumes

    @property
    def num_patches(self) -> int:
        return self.rows * self.cols


@dataclass(frozen=True)
class InstructionEmbedding:
    """Instruction embeddings ``(B, L, d_l)`` and their mask ``(B, L)`` (True = a real token)."""

    tokens: torch.Tensor
    mask: torch.Tensor


@dataclass(frozen=True)
class BackboneReference:
    """How a wrapper finds its backbone again: an adapter type and a Hub repo id or local path."""

    adapter: str
    path: str
    revision: str | None = None


def freeze(module: nn.Module) -> nn.Module:
    """Eval mode and no gradients (owners re-apply it in their ``train()``, see FrozenVLABackbone)."""
    module.eval()
    module.requires_grad_(False)
    return module


class FrozenVLABackbone(nn.Module, abc.ABC):
    """The three parts of a frozen VLA that AHEAD uses (module docstring)."""

    grid: PatchGrid
    token_dim: int
    action_dim: int
    chunk_size: int

    def train(self, mode: bool = True) -> FrozenVLABackbone:
        """Stays in eval mode: a wrapper's ``.train()`` must not switch on dropout in the frozen VLA."""
        del mode
        return super().train(False)

    @abc.abstractmethod
    def reference(self) -> BackboneReference:
        """Where this backbone's weights live (saved by wrappers instead of the weights)."""

    @abc.abstractmethod
    def preprocess_images(self, images: torch.Tensor) -> torch.Tensor:
        """The VLA's own image preprocessing of ``(B, 3, H, W)`` float images in [0, 1]."""

    @abc.abstractmethod
    def encode_patches(self, images: torch.Tensor) -> torch.Tensor:
        """Patch tokens ``(B, N, d)`` of preprocessed images, row-major over :attr:`grid`."""

    @abc.abstractmethod
    def encode_instruction(self, instructions: list[str]) -> InstructionEmbedding:
        """Instruction embeddings of free-form text."""

    @abc.abstractmethod
    def decode_actions(
        self, patch_tokens: torch.Tensor, instruction: InstructionEmbedding, state: torch.Tensor | None
    ) -> torch.Tensor:
        """The action chunk ``(B, K, A)`` the VLA decodes from a (possibly predicted) token grid."""

    def robot_patches(self, state: torch.Tensor, radius: int) -> torch.Tensor:
        """``(B, N)`` bool: the patches within ``radius`` (Chebyshev, in patches) of where the robot's hand is
        in the image, from the (normalized) ``state`` and the camera calibration; used by AHEAD's
        ``keep_hand_tokens_radius``. A backbone that knows neither says so."""
        del state, radius
        raise BackboneError(
            f"{type(self).__name__} does not know where the robot's hand is in its image (it needs the TCP from "
            "the state and a camera calibration); run AHEAD with --policy.keep_hand_tokens_radius=null"
        )


def check_images(images: torch.Tensor, grid: PatchGrid, owner: str) -> None:
    """Channel-first float RGB of the encoder's size, or a clear error that says what to change."""
    if images.ndim != 4:
        raise BackboneError(f"{owner}: images must be (B, 3, H, W); got shape {tuple(images.shape)}")
    if images.shape[1] != 3:
        hint = " (channel-last? permute to (B, 3, H, W))" if images.shape[-1] == 3 else ""
        raise BackboneError(f"{owner}: images must have 3 RGB channels first; got shape {tuple(images.shape)}{hint}")
    if tuple(images.shape[-2:]) != grid.image_size:
        raise BackboneError(
            f"{owner}: images must be {grid.image_size[0]}x{grid.image_size[1]}; got "
            f"{images.shape[-2]}x{images.shape[-1]}. Resize them (the env's --env.image_size) or use a backbone "
            "trained at that size."
        )
    if not torch.is_floating_point(images):
        raise BackboneError(f"{owner}: images must be float in [0, 1] (LeRobot's convention); got {images.dtype}")


def check_instructions(instructions: list[str], owner: str) -> None:
    if not instructions or any(not isinstance(t, str) or not t.strip() for t in instructions):
        raise BackboneError(
            f"{owner}: every sample needs a non-empty instruction (the dataset's or env's `task` text); "
            f"got {instructions!r}"
        )
