"""RAFT optical flow (Teed & Deng, ECCV 2020) from torchvision: the paper's motion estimator.

Section 4.1 and Appendix A ("Motion Estimation Details") compute every flow field with RAFT. The
paper does not say which size; "RAFT" without qualifier is the original model, so the default
``variant`` here is ``"large"`` (torchvision ``raft_large``, 5.3M parameters, C+T+S+K+H weights);
``"small"`` (``raft_small``, 1.0M, C+T weights) is ~3x cheaper. On a CPU RAFT costs ~0.4 s per
224x224 pair even for ``raft_small``, which is why this project's CPU default is DIS.

Weights, in order of preference:

1. ``weights_path``: a local ``.pth`` state dict (e.g. torchvision's file, copied by hand);
2. torchvision's usual cache, ``$TORCH_HOME/hub/checkpoints/<file>`` (default ``~/.cache/torch``);
3. a download from ``download.pytorch.org`` into that cache, if ``allow_download``.

When none works, :class:`RaftWeightsError` names the file, the URL and the fix; there is never a
silent fall back to random weights. ``random_init=True`` builds an untrained network on purpose, for
shape tests and timing only: its flow is meaningless.

RAFT needs H and W divisible by 8 and at least 128 (its 4-level correlation pyramid pools the 1/8
feature map three times). Smaller frames are upsampled so the short side reaches ``min_size``,
frames are then edge-padded to multiples of 8, and the flow is cropped, resized back and rescaled
to the input's pixel units.
"""

from __future__ import annotations

from pathlib import Path
from typing import ClassVar

import numpy as np
import torch
from torch.nn import functional
from torchvision.models.optical_flow import Raft_Large_Weights, Raft_Small_Weights, raft_large, raft_small

from lerobot_ahead.motion.base import FlowEstimator
from lerobot_ahead.motion.errors import InvalidParameterError, RaftWeightsError

RAFT_VARIANTS = {
    "small": (raft_small, Raft_Small_Weights.DEFAULT),
    "large": (raft_large, Raft_Large_Weights.DEFAULT),
}
RAFT_MIN_SIZE = 128  # torchvision meta["min_size"]: feature maps must be >= 16 after the /8 encoder


def torchvision_cache_file(variant: str) -> Path:
    """Where torchvision keeps (or would download) the default weights of ``raft_<variant>``."""
    _, weights = RAFT_VARIANTS[variant]
    return Path(torch.hub.get_dir()) / "checkpoints" / Path(weights.url).name


def _missing_weights_message(variant: str, reason: str) -> str:
    _, weights = RAFT_VARIANTS[variant]
    cache = torchvision_cache_file(variant)
    return (
        f"RAFT weights for raft_{variant} are not available: {reason}. Fix one of: (a) on a machine "
        f'with internet run `python -c "from torchvision.models.optical_flow import raft_{variant}, '
        f'{type(weights).__name__}; raft_{variant}(weights={type(weights).__name__}.DEFAULT)"` and copy '
        f"{cache.name} (from {weights.url}) to {cache}; (b) pass weights_path=/path/to/{cache.name}; "
        f"(c) use the CPU estimator make_flow_estimator('dis')."
    )


def _load_state_dict(model: torch.nn.Module, path: Path, variant: str) -> None:
    try:
        state = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # truncated file, not a torch file, pickled code (weights_only refuses)
        raise RaftWeightsError(f"{path} could not be read as a torch state dict: {err}") from err
    try:
        model.load_state_dict(state)
    except (RuntimeError, TypeError, AttributeError) as err:  # another model's keys, or not a dict
        raise RaftWeightsError(f"{path} is not a torchvision raft_{variant} state dict: {err}") from err


class RaftFlowEstimator(FlowEstimator):
    """torchvision RAFT behind the :class:`FlowEstimator` contract (uint8 RGB -> pixels, x right)."""

    name: ClassVar[str] = "raft"

    def __init__(
        self,
        variant: str = "large",
        weights_path: str | Path | None = None,
        *,
        allow_download: bool = True,
        random_init: bool = False,
        device: str | torch.device = "cpu",
        num_flow_updates: int = 12,
        min_size: int = RAFT_MIN_SIZE,
    ) -> None:
        if variant not in RAFT_VARIANTS:
            raise InvalidParameterError(f"unknown RAFT variant {variant!r}; valid: {sorted(RAFT_VARIANTS)}")
        if min_size < RAFT_MIN_SIZE or num_flow_updates < 1:
            raise InvalidParameterError(
                f"need min_size >= {RAFT_MIN_SIZE} and num_flow_updates >= 1, got {min_size=}, {num_flow_updates=}"
            )
        self.variant = variant
        self.weights_path = None if weights_path is None else Path(weights_path)
        self.random_init = random_init
        self.device = torch.device(device)
        self.num_flow_updates = num_flow_updates
        self.min_size = min_size
        self._model = self._build(allow_download).to(self.device).eval()

    def _build(self, allow_download: bool) -> torch.nn.Module:
        builder, weights = RAFT_VARIANTS[self.variant]
        model = builder(weights=None, progress=False)
        if self.random_init:
            return model
        if self.weights_path is not None:
            if not self.weights_path.is_file():
                raise RaftWeightsError(_missing_weights_message(self.variant, f"no file at {self.weights_path}"))
            _load_state_dict(model, self.weights_path, self.variant)
            return model
        cache = torchvision_cache_file(self.variant)
        if not cache.is_file() and not allow_download:
            raise RaftWeightsError(
                _missing_weights_message(self.variant, f"no file at {cache} and allow_download=False")
            )
        try:  # torchvision's loader: reads the cache, else downloads into it (hash-checked)
            model.load_state_dict(weights.get_state_dict(progress=False, check_hash=True))
        except (OSError, RuntimeError) as err:  # URLError is an OSError
            reason = f"no file at {cache} and the download of {weights.url} failed ({err})"
            raise RaftWeightsError(_missing_weights_message(self.variant, reason)) from err
        return model

    def _network_size(self, height: int, width: int) -> tuple[int, int]:
        """Size the frames are resized to: short side >= ``min_size`` (aspect kept), then as is."""
        scale = max(1.0, self.min_size / min(height, width))
        return round(height * scale), round(width * scale)

    def _preprocess(self, rgb: np.ndarray, size: tuple[int, int]) -> tuple[torch.Tensor, list[int]]:
        """uint8 ``(B, H, W, 3)`` -> float ``(B, 3, H8, W8)`` in [-1, 1] and the pad amounts."""
        x = torch.from_numpy(np.ascontiguousarray(rgb)).to(self.device).permute(0, 3, 1, 2).float()
        x = x / 127.5 - 1.0  # torchvision's OpticalFlow transform: [0, 1] then normalize(0.5, 0.5)
        if tuple(x.shape[-2:]) != size:
            x = functional.interpolate(x, size=size, mode="bilinear", align_corners=False)
        pad_h, pad_w = -size[0] % 8, -size[1] % 8
        pad = [pad_w // 2, pad_w - pad_w // 2, pad_h // 2, pad_h - pad_h // 2]  # left right top bottom
        return functional.pad(x, pad, mode="replicate"), pad

    @torch.inference_mode()
    def _estimate_batch(self, prev_rgb: np.ndarray, next_rgb: np.ndarray) -> np.ndarray:
        height, width = prev_rgb.shape[1:3]
        size = self._network_size(height, width)
        prev_t, pad = self._preprocess(prev_rgb, size)
        next_t, _ = self._preprocess(next_rgb, size)
        flow = self._model(prev_t, next_t, num_flow_updates=self.num_flow_updates)[-1]  # (B, 2, H8, W8)
        left, top = pad[0], pad[2]
        flow = flow[:, :, top : top + size[0], left : left + size[1]]  # (B, 2, h, w)
        if size != (height, width):  # back to input pixels: resample, then rescale the vectors
            flow = functional.interpolate(flow, size=(height, width), mode="bilinear", align_corners=False)
            flow = flow * flow.new_tensor([width / size[1], height / size[0]]).view(1, 2, 1, 1)
        return flow.permute(0, 2, 3, 1).float().cpu().numpy()  # (B, H, W, 2)

    def _estimate_pair(self, prev_rgb: np.ndarray, next_rgb: np.ndarray) -> np.ndarray:
        return self._estimate_batch(prev_rgb[None], next_rgb[None])[0]  # (H, W, 2)
