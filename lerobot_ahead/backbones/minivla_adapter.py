"""The embedded `minivla` behind :class:`FrozenVLABackbone` (paper Section 3).

Loads a `minivla` checkpoint (local folder or Hub repo id, through LeRobot's ``from_pretrained``),
freezes it, and exposes its patch encoder, instruction encoder and action decoder. Actions are in the
policy's normalized space; the checkpoint's own post-processor unnormalizes them, as it does for the
unwrapped policy.

Two places to cut the same frozen VLA (the adapter name picks, ``--policy.backbone_adapter``):

- ``minivla``: the patch tokens are the vision encoder's output, after its transformer over all 196
  patches; every token carries context from the whole image.
- ``minivla_stem``: the patch tokens are the convolutional stem's per-patch features, before the position
  embeddings and the transformer encoder, which become part of the frozen action decoder ``pi``. Each token
  then sees only its patch and the pixels around it, so an object that moves changes the tokens where it
  was and where it goes, and nothing else: the paper's splice (predicted tokens at the selection, the current
  observation's everywhere else, Eq. grid-reassembly) is then the whole future grid up to those tokens,
  which it is not after a global encoder (docs/ahead.md, "The splice's own ceiling"). Same weights, same
  actions (the splice identity holds for both cuts).
"""

from __future__ import annotations

from pathlib import Path

import torch

from lerobot_ahead.backbones.interface import (
    BackboneError,
    BackboneReference,
    FrozenVLABackbone,
    InstructionEmbedding,
    freeze,
)
from lerobot_ahead.policies.minivla.modeling_minivla import MiniVLAPolicy


class MiniVLABackbone(FrozenVLABackbone):
    """A frozen `minivla` policy as a backbone, its tokens the vision encoder's output."""

    adapter = "minivla"

    def __init__(self, policy: MiniVLAPolicy, reference: BackboneReference) -> None:
        super().__init__()
        self.policy = freeze(policy)
        self._reference = reference
        self.grid = policy.model.grid
        self.token_dim = policy.config.dim_model
        self.action_dim = policy.config.action_feature.shape[0]
        self.chunk_size = policy.config.chunk_size

    @classmethod
    def from_pretrained(cls, path: str, revision: str | None = None) -> MiniVLABackbone:
        from lerobot.configs.policies import PreTrainedConfig

        local = Path(path)
        if local.exists() and not (local / "config.json").exists():
            raise BackboneError(f"{path} has no config.json: point at a folder written by save_pretrained")
        try:
            config = PreTrainedConfig.from_pretrained(path, revision=revision)
        except Exception as err:
            raise BackboneError(
                f"Could not load a backbone config from {path!r} ({err}). Give a local minivla checkpoint "
                "folder (e.g. checkpoints/minivla_static) or a Hub repo id that is in the local HF cache."
            ) from err
        if config.type != "minivla":
            raise BackboneError(f"{path} is a {config.type!r} checkpoint; this adapter loads 'minivla' checkpoints")
        policy = MiniVLAPolicy.from_pretrained(path, revision=revision)
        return cls(policy, BackboneReference(cls.adapter, str(path), revision))

    def reference(self) -> BackboneReference:
        return self._reference

    def preprocess_images(self, images: torch.Tensor) -> torch.Tensor:
        return self.policy.model.preprocess_images(images)

    @torch.no_grad()
    def encode_patches(self, images: torch.Tensor) -> torch.Tensor:
        return self.policy.model.encode_patches(images)

    def encode_instruction(self, instructions: list[str]) -> InstructionEmbedding:
        return self.policy.encode_instruction(instructions)

    def decode_actions(
        self, patch_tokens: torch.Tensor, instruction: InstructionEmbedding, state: torch.Tensor | None
    ) -> torch.Tensor:
        if state is None:
            raise BackboneError("minivla decodes from proprioception too: pass the normalized observation.state")
        self.check_token_grid(patch_tokens)
        # No torch.no_grad here: the weights are frozen, but AHEAD's alignment stage (paper Eq.
        # alignment-loss) back-propagates the action error through the decoder into its input tokens.
        return self.policy.model.decode_actions(patch_tokens, instruction, state)

    def check_token_grid(self, patch_tokens: torch.Tensor) -> None:
        """A clear error unless ``patch_tokens`` is ``(B, N, d)`` on this VLA's grid."""
        if patch_tokens.shape[1:] != (self.grid.num_patches, self.token_dim):
            raise BackboneError(
                f"minivla decodes a ({self.grid.num_patches}, {self.token_dim}) token grid; got "
                f"{tuple(patch_tokens.shape[1:])}"
            )

    def robot_patches(self, state: torch.Tensor, radius: int) -> torch.Tensor:
        """The patches around the TCP (the state's first three entries, unnormalized with the statistics the
        camera readout holds) projected through the checkpoint's nominal camera (``keypoint_camera_*``)."""
        head = self.policy.model.object_head
        camera = getattr(head, "camera", None)
        if camera is None or not hasattr(head, "tcp_mean"):
            raise BackboneError(
                "this minivla checkpoint has no camera readout (a geometric voting object head with "
                "keypoint_camera_*), so it cannot place the hand in the image; run AHEAD with "
                "--policy.keep_hand_tokens_radius=null"
            )
        tcp = state[..., :3].to(head.tcp_mean.dtype) * head.tcp_std + head.tcp_mean
        row, col = camera(tcp).round().unbind(-1)  # (B,) each, in patches
        index = torch.arange(self.grid.num_patches, device=state.device)
        rows, cols = index // self.grid.cols, index % self.grid.cols
        return ((rows[None] - row[:, None]).abs() <= radius) & ((cols[None] - col[:, None]).abs() <= radius)


class MiniVLAStemBackbone(MiniVLABackbone):
    """A frozen `minivla` cut after its convolutional stem (module docstring): tokens are the stem's per-patch
    features; the position embeddings, the transformer encoder and the action decoder decode them."""

    adapter = "minivla_stem"

    def __init__(self, policy: MiniVLAPolicy, reference: BackboneReference) -> None:
        if policy.config.patch_stem != "conv":
            raise BackboneError(
                f"{reference.path} has patch_stem={policy.config.patch_stem!r}: the minivla_stem cut needs a "
                "convolutional stem (patch_stem=conv), whose features are local to their patch; use "
                "--policy.backbone_adapter=minivla for this checkpoint"
            )
        super().__init__(policy, reference)

    @torch.no_grad()
    def encode_patches(self, images: torch.Tensor) -> torch.Tensor:
        return self.policy.model.embed_patches(images)

    def decode_actions(
        self, patch_tokens: torch.Tensor, instruction: InstructionEmbedding, state: torch.Tensor | None
    ) -> torch.Tensor:
        self.check_token_grid(patch_tokens)  # before the encoder, whose reshape would fail less clearly
        return super().decode_actions(self.policy.model.contextualize(patch_tokens), instruction, state)
