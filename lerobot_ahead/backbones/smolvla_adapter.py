"""LeRobot's SmolVLA behind :class:`FrozenVLABackbone` (paper Section 3).

SmolVLA (LeRobot ``policies/smolvla``) builds a VLM prefix ``[image tokens per camera, language tokens,
state token]`` and lets its flow-matching action expert cross-attend to that prefix's key/value cache
while it integrates noise into an action chunk (``VLAFlowMatching.sample_actions``). For AHEAD:

- patch tokens ``phi(o_t)`` are ``SmolVLMWithExpertModel.embed_image``: SigLIP patches after the
  connector's pixel shuffle and projection, ``(B, N, d)`` row-major. For ``lerobot/smolvla_base``
  (SmolVLM2-500M, SigLIP 16-px patches at 512x512, pixel-shuffle factor 4) that is an 8x8 grid,
  N=64, d=960 (the text model's width);
- instruction embeddings ``e_l`` are the text model's input embeddings of the instruction, tokenized
  exactly as SmolVLA's processor does (newline appended, right-padded, ``tokenizer_max_length``);
- the action decoder ``pi`` is SmolVLA's own ``sample_actions``, run unchanged, with the given tokens
  spliced where ``embed_prefix`` puts the camera's image embeddings (see :meth:`_spliced_prefix`).

Choices, documented here because the paper is written for OpenVLA:

- One camera. AHEAD watches one fixed third-person camera; ``camera_key`` picks it among the
  checkpoint's image features. The other cameras are left out of the prefix, exactly what SmolVLA
  itself does when a batch lacks them; ``empty_cameras`` blank slots are kept as SmolVLA adds them.
- The grid is stated in the pixels of the camera image AHEAD feeds (so motion pooling tiles it), not
  in SmolVLA's 512x512 encoder pixels: a square ``image_size`` whose side divides by the token grid
  (224 -> 28-px patches). Letterboxed (non-square) cameras are refused: their padding would shift the
  grid.
- Flow-matching noise. SmolVLA samples fresh noise per call; :meth:`decode_actions` takes an optional
  ``noise`` ``(B, chunk_size, max_action_dim)`` so a caller can fix it (the splice identity does).
- Gradients flow from actions back to the given tokens (to train AHEAD's alignment layer through the
  frozen decoder, appendix "Feature Alignment Layer"); SmolVLA's own parameters never require gradients.
- The SmolVLA policy is kept out of the module registry: this backbone's ``state_dict`` is empty, so a
  wrapper's checkpoint never holds SmolVLA weights and its ``load_state_dict`` (strict or not) cannot
  overwrite them. ``.to()``/``.cuda()`` still reach it (``_apply``). Tokens come back float32; they are
  cast back to the VLM's dtype (bfloat16 for ``smolvla_base``) losslessly when decoded.

Actions are in the policy's normalized space (its post-processor unnormalizes them), as for minivla.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path

import torch
from lerobot.utils.constants import OBS_STATE

from lerobot_ahead.backbones.interface import (
    BackboneError,
    BackboneReference,
    FrozenVLABackbone,
    InstructionEmbedding,
    PatchGrid,
    check_images,
    check_instructions,
    freeze,
)

ADAPTER = "smolvla"
EMPTY_CAMERA_PREFIX = "observation.images.empty_camera_"  # SmolVLAConfig.validate_features adds these keys


def patch_grid_for(
    encoder_size: int, vision_patch_size: int, scale_factor: int, image_size: tuple[int, int]
) -> PatchGrid:
    """SmolVLA's token grid over a square camera image of ``image_size`` pixels.

    SigLIP cuts the ``encoder_size``-px square into ``encoder_size / vision_patch_size`` patches per
    side; the connector's pixel shuffle merges ``scale_factor x scale_factor`` of them per token.
    ``smolvla_base``: 512 / 16 / 4 = 8 tokens per side, so 224-px camera images give 28-px patches.
    """
    if encoder_size % (vision_patch_size * scale_factor):
        raise BackboneError(
            f"smolvla: the {encoder_size}-px encoder input does not tile into {vision_patch_size}-px SigLIP "
            f"patches merged {scale_factor}x{scale_factor} by pixel shuffle"
        )
    side = encoder_size // vision_patch_size // scale_factor
    height, width = image_size
    if height != width or height % side:
        raise BackboneError(
            f"smolvla: a {height}x{width} camera image does not tile into SmolVLA's {side}x{side} token grid: "
            f"SmolVLA letterboxes non-square images (which shifts the grid). Use a square image whose side is "
            f"a multiple of {side} (e.g. {side * 28} or {side * 32}) via image_size=."
        )
    return PatchGrid(side, side, height // side, (height, width))


class SmolVLABackbone(FrozenVLABackbone):
    """A frozen LeRobot ``SmolVLAPolicy`` as a backbone (module docstring)."""

    def __init__(
        self,
        policy: torch.nn.Module,
        reference: BackboneReference,
        camera_key: str | None = None,
        image_size: tuple[int, int] | None = None,
    ) -> None:
        super().__init__()
        from lerobot.policies.smolvla.modeling_smolvla import SmolVLAPolicy

        if not isinstance(policy, SmolVLAPolicy):
            raise BackboneError(f"SmolVLABackbone wraps a SmolVLAPolicy; got {type(policy).__name__}")
        object.__setattr__(self, "policy", freeze(policy))  # outside the registry: see module docstring
        self._reference = reference
        config = policy.config
        self.camera_key = _resolve_camera(list(config.image_features), camera_key)
        if image_size is None:
            image_size = tuple(config.image_features[self.camera_key].shape[-2:])
        vlm = self.vlm.vlm.config
        if config.resize_imgs_with_padding is None:
            self.encoder_size = tuple(image_size)
        else:  # SmolVLA stores (width, height)
            self.encoder_size = (config.resize_imgs_with_padding[1], config.resize_imgs_with_padding[0])
        _check_no_letterbox(tuple(image_size), self.encoder_size)
        self.grid = patch_grid_for(
            self.encoder_size[0], vlm.vision_config.patch_size, vlm.scale_factor, tuple(image_size)
        )
        self.token_dim = vlm.text_config.hidden_size
        self.instruction_dim = vlm.text_config.hidden_size
        self.action_dim = config.action_feature.shape[0]
        self.chunk_size = config.chunk_size
        self.state_dim = config.robot_state_feature.shape[0] if config.robot_state_feature else None

    @property
    def vlm(self) -> torch.nn.Module:
        """SmolVLA's ``SmolVLMWithExpertModel`` (VLM plus action expert)."""
        return self.policy.model.vlm_with_expert

    @classmethod
    def from_pretrained(
        cls,
        path: str,
        revision: str | None = None,
        *,
        camera_key: str | None = None,
        image_size: tuple[int, int] | None = None,
        device: str | None = None,
    ) -> SmolVLABackbone:
        """Load ``lerobot/smolvla_base`` or a fine-tuned SmolVLA through ``SmolVLAPolicy.from_pretrained``.

        ``path`` is a Hub repo id or a local folder written by ``save_pretrained``. SmolVLA also loads the
        VLM config and processor named by its ``vlm_model_name`` (and its weights when
        ``load_vlm_weights`` is set, as in ``smolvla_base``): offline, both must be in the HF cache.
        """
        from lerobot.configs.policies import PreTrainedConfig
        from lerobot.policies.smolvla.modeling_smolvla import SmolVLAPolicy

        local = Path(path)
        if local.exists() and not (local / "config.json").exists():
            raise BackboneError(f"{path} has no config.json: point at a folder written by save_pretrained")
        try:
            config = PreTrainedConfig.from_pretrained(path, revision=revision)
        except Exception as err:
            raise BackboneError(
                f"Could not load a backbone config from {path!r} ({err}). Give a local SmolVLA checkpoint folder "
                "or a Hub repo id (e.g. lerobot/smolvla_base) that is reachable or in the local HF cache."
            ) from err
        if config.type != ADAPTER:
            raise BackboneError(f"{path} is a {config.type!r} checkpoint; this adapter loads 'smolvla' checkpoints")
        if device is not None:
            config.device = device
        try:
            policy = SmolVLAPolicy.from_pretrained(path, config=config, revision=revision)
        except OSError as err:
            raise BackboneError(
                f"Could not build SmolVLA from {path!r}: its VLM {config.vlm_model_name!r} (vlm_model_name) or its "
                f"weights could not be loaded ({err}). Offline, put both in the HF cache and set HF_HUB_OFFLINE=1."
            ) from err
        return cls(policy, BackboneReference(ADAPTER, str(path), revision), camera_key, image_size)

    def reference(self) -> BackboneReference:
        return self._reference

    def train(self, mode: bool = True) -> SmolVLABackbone:
        super().train(mode)
        self.policy.eval()  # not a registered child, so nn.Module.train does not reach it
        return self

    def _apply(self, fn: Callable[[torch.Tensor], torch.Tensor], recurse: bool = True) -> SmolVLABackbone:
        self.policy._apply(fn, recurse)
        return super()._apply(fn, recurse)

    @property
    def device(self) -> torch.device:
        return self.policy.model.state_proj.weight.device

    def preprocess_images(self, images: torch.Tensor) -> torch.Tensor:
        """SmolVLA's ``prepare_images`` for the chosen camera: resize to the encoder size, map [0,1] -> [-1,1]."""
        check_images(images, self.grid, ADAPTER)
        prepared, _ = self.policy.prepare_images({self.camera_key: images})
        return prepared[0]

    @torch.no_grad()
    def encode_patches(self, images: torch.Tensor) -> torch.Tensor:
        """Preprocessed ``(B, 3, 512, 512)`` -> image embeddings ``(B, N, d)`` float32, row-major over the grid."""
        expected = (3, *self.encoder_size)
        if images.ndim != 4 or tuple(images.shape[1:]) != expected:
            raise BackboneError(
                f"smolvla encodes preprocessed images of shape (B, {expected[0]}, {expected[1]}, {expected[2]}); got "
                f"{tuple(images.shape)}. Pass the output of preprocess_images."
            )
        tokens = self.vlm.embed_image(images)  # (B, N, d)
        if tokens.shape[1] != self.grid.num_patches:
            raise BackboneError(
                f"smolvla produced {tokens.shape[1]} image tokens, expected {self.grid.num_patches} for a "
                f"{self.grid.rows}x{self.grid.cols} grid: the VLM config and resize_imgs_with_padding disagree"
            )
        return tokens.float()

    @torch.no_grad()
    def encode_instruction(self, instructions: list[str]) -> InstructionEmbedding:
        """Text-model input embeddings ``(B, L, d)`` of the instructions, tokenized as SmolVLA's processor does."""
        check_instructions(instructions, ADAPTER)
        config = self.policy.config
        texts = [t if t.endswith("\n") else f"{t}\n" for t in instructions]  # NewLineTaskProcessorStep
        batch = self.vlm.processor.tokenizer(  # TokenizerProcessorStep's arguments in make_smolvla_pre_post_processors
            texts,
            max_length=config.tokenizer_max_length,
            truncation=True,
            padding=config.pad_language_to,
            padding_side="right",
            return_tensors="pt",
        )
        ids = batch["input_ids"].to(self.device)
        tokens = self.vlm.embed_language_tokens(ids).float()  # (B, L, d)
        return InstructionEmbedding(tokens, batch["attention_mask"].to(device=self.device, dtype=torch.bool))

    def sample_noise(self, batch_size: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """Flow-matching start noise ``(B, chunk_size, max_action_dim)``, standard normal like SmolVLA's own."""
        shape = (batch_size, self.chunk_size, self.policy.config.max_action_dim)
        return torch.randn(shape, generator=generator, dtype=torch.float32).to(self.device)

    def decode_actions(
        self,
        patch_tokens: torch.Tensor,
        instruction: InstructionEmbedding,
        state: torch.Tensor | None,
        noise: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """SmolVLA's action chunk ``(B, K, A)`` from a (possibly predicted) token grid.

        ``state`` is the normalized ``observation.state`` ``(B, S)``; ``noise`` fixes the flow-matching
        start (default: fresh standard normal noise, as SmolVLA samples it). Not thread-safe: the splice
        briefly redirects two of SmolVLA's embedding methods on this instance.
        """
        batch = self._check_decode_inputs(patch_tokens, instruction, state, noise)
        config = self.policy.config
        if config.adapt_to_pi_aloha:
            state = self.policy._pi_aloha_decode_state(state.clone())
        padded_state = self.policy.prepare_state({OBS_STATE: state})
        dtype = next(self.vlm.get_vlm_model().connector.parameters()).dtype
        images = [patch_tokens.to(dtype)]
        masks = [torch.ones(batch, dtype=torch.bool, device=patch_tokens.device)]
        for _ in range(config.empty_cameras):  # the blank slots SmolVLA adds for absent cameras
            with torch.no_grad():
                blank = torch.full((batch, 3, *self.encoder_size), -1.0, device=patch_tokens.device)
                images.append(self.vlm.embed_image(blank))
            masks.append(torch.zeros(batch, dtype=torch.bool, device=patch_tokens.device))
        text_dtype = self.vlm.get_vlm_model().text_model.get_input_embeddings().weight.dtype
        with self._spliced_prefix():
            actions = self.policy.model.sample_actions(
                images, masks, instruction.tokens.to(text_dtype), instruction.mask, padded_state, noise=noise
            )
        actions = actions[:, :, : self.action_dim]  # SmolVLAPolicy._get_action_chunk: unpad, then aloha
        if config.adapt_to_pi_aloha:
            actions = self.policy._pi_aloha_encode_actions(actions)
        return actions

    @contextmanager
    def _spliced_prefix(self) -> Iterator[None]:
        """Let ``embed_prefix`` take given image tokens and instruction embeddings as already embedded.

        Inside, ``embed_image`` passes its input through and ``embed_language_tokens`` passes float
        input through (integer ids, e.g. SmolVLA's optional image special tokens, are still embedded).
        Every other line of SmolVLA's prefix (the sqrt(d) scaling, masks, state token, padding) and of
        its denoising loop runs unchanged, so decoding the VLA's own tokens reproduces its action.
        """
        vlm = self.vlm
        embed_language = vlm.embed_language_tokens
        vlm.embed_image = lambda tokens: tokens
        vlm.embed_language_tokens = lambda x: x if torch.is_floating_point(x) else embed_language(x)
        try:
            yield
        finally:
            del vlm.embed_image, vlm.embed_language_tokens  # the class methods show through again

    def _check_decode_inputs(
        self,
        patch_tokens: torch.Tensor,
        instruction: InstructionEmbedding,
        state: torch.Tensor | None,
        noise: torch.Tensor | None,
    ) -> int:
        grid = (self.grid.num_patches, self.token_dim)
        if patch_tokens.ndim != 3 or tuple(patch_tokens.shape[1:]) != grid:
            raise BackboneError(f"smolvla decodes a {grid} token grid per sample; got {tuple(patch_tokens.shape)}")
        batch = patch_tokens.shape[0]
        tokens, mask = instruction.tokens, instruction.mask
        if tokens.ndim != 3 or tokens.shape[0] != batch or tokens.shape[2] != self.instruction_dim:
            raise BackboneError(
                f"smolvla needs instruction embeddings (B={batch}, L, {self.instruction_dim}) from its own "
                f"encode_instruction; got {tuple(tokens.shape)}"
            )
        if tuple(mask.shape) != tuple(tokens.shape[:2]) or mask.dtype != torch.bool:
            raise BackboneError(
                f"instruction mask must be bool {tuple(tokens.shape[:2])}; got {mask.dtype} {tuple(mask.shape)}"
            )
        if state is None:
            raise BackboneError("smolvla decodes from proprioception too: pass the normalized observation.state")
        width = self.state_dim or self.policy.config.max_state_dim
        if (
            state.ndim != 2
            or state.shape[0] != batch
            or state.shape[1] > width
            or (self.state_dim and state.shape[1] != width)
        ):
            raise BackboneError(f"smolvla state must be (B={batch}, {width}); got {tuple(state.shape)}")
        if noise is not None:
            shape = (batch, self.chunk_size, self.policy.config.max_action_dim)
            if tuple(noise.shape) != shape:
                raise BackboneError(f"smolvla noise must be {shape} (see sample_noise); got {tuple(noise.shape)}")
        return batch


def _resolve_camera(image_keys: list[str], camera_key: str | None) -> str:
    cameras = [k for k in image_keys if not k.startswith(EMPTY_CAMERA_PREFIX)]
    if camera_key is None:
        if len(cameras) != 1:
            raise BackboneError(
                f"this SmolVLA checkpoint has {len(cameras)} cameras {cameras}; AHEAD feeds one fixed third-person "
                "camera: pass camera_key= one of them (the others are left out, as when a batch lacks them)"
            )
        return cameras[0]
    if camera_key not in cameras:
        raise BackboneError(f"camera_key {camera_key!r} is not a camera of this SmolVLA checkpoint: {cameras}")
    return camera_key


def _check_no_letterbox(image_size: tuple[int, int], encoder_size: tuple[int, int]) -> None:
    """``resize_with_pad``'s own arithmetic: the camera image must fill the encoder input exactly."""
    height, width = image_size
    ratio = max(width / encoder_size[1], height / encoder_size[0])
    if (int(height / ratio), int(width / ratio)) != encoder_size:
        raise BackboneError(
            f"smolvla: a {height}x{width} camera image is letterboxed to {encoder_size[0]}x{encoder_size[1]} by "
            "SmolVLA's resize_with_pad, which shifts its token grid off the image. Use a square camera image "
            "(e.g. image_size=(224, 224))."
        )
