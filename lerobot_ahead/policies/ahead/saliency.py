"""Language-and-motion saliency: which patch tokens the world model predicts.

Paper: Section 4.1 (Eq. motion-saliency) and Appendix A "Language-and-Motion Saliency Details"
(Eq. spatial-attention). A learned cross-attention from the motion-enriched tokens ``v~_t`` (d + 4)
to the instruction embeddings ``e_l`` gives per-token relevance ``M~ = sigmoid(CrossAttn(v~_t, e_l))``;
a 1-token morphological dilation (3x3 max over the patch grid) widens it to object boundaries; a
motion floor ``M_i = max(M~_i, alpha * 1[|V_i| > tau_flow])`` lets fast movers through; and
``S = {i : M_i > 0.2}``.

Variable |S| per sample is batched with a fixed-width index tensor and a keep mask
(:func:`select_tokens`): the selected tokens of every sample are gathered, most salient first, into
``(B, S_max)`` indices, padded positions masked. No per-sample Python loop.
"""

from dataclasses import dataclass

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from lerobot_ahead.backbones.interface import InstructionEmbedding


@dataclass
class SaliencyOutput:
    logits: Tensor  # (B, N) pre-sigmoid language relevance
    language: Tensor  # (B, N) M~ after dilation
    scores: Tensor  # (B, N) M with the motion floor
    selected: Tensor  # (B, N) bool, M > threshold


@dataclass
class SelectedTokens:
    """Gathered selection: ``index (B, S_max)`` into the grid, ``keep (B, S_max)`` real (not padding)."""

    index: Tensor
    keep: Tensor

    @property
    def counts(self) -> Tensor:
        return self.keep.sum(dim=1)


class LanguageMotionSaliency(nn.Module):
    """Cross-attention saliency head with dilation and the motion floor (module docstring)."""

    def __init__(
        self,
        token_dim: int,
        instruction_dim: int,
        grid: tuple[int, int],
        dim: int = 128,
        heads: int = 4,
        alpha_motion: float = 0.5,
        threshold: float = 0.2,
        dilation: int = 1,
    ) -> None:
        super().__init__()
        if dim % heads:
            raise ValueError(f"saliency dim {dim} must be divisible by heads {heads}")
        self.grid, self.heads = grid, heads
        self.alpha_motion, self.threshold, self.dilation = alpha_motion, threshold, dilation
        self.query_norm = nn.LayerNorm(token_dim + 4)
        self.query = nn.Linear(token_dim + 4, dim)
        self.key_value = nn.Linear(instruction_dim, 2 * dim)
        self.out = nn.Linear(dim, dim)
        self.head = nn.Sequential(nn.LayerNorm(dim), nn.Linear(dim, 1))

    def forward(
        self, enriched: Tensor, instruction: InstructionEmbedding, speed: Tensor, tau_flow: float | None
    ) -> SaliencyOutput:
        """``enriched (B, N, d+4)``, ``speed (B, N)`` = |V| in px/s, ``tau_flow`` in px/s (None: no floor)."""
        b, n, _ = enriched.shape
        dim = self.query.out_features
        q = self.query(self.query_norm(enriched)).view(b, n, self.heads, dim // self.heads).transpose(1, 2)
        words = instruction.tokens.to(enriched.device, enriched.dtype)
        kv = self.key_value(words).view(b, words.shape[1], 2, self.heads, dim // self.heads).permute(2, 0, 3, 1, 4)
        mask = instruction.mask.to(enriched.device)[:, None, None, :]  # (B, 1, 1, L)
        attended = F.scaled_dot_product_attention(q, kv[0], kv[1], attn_mask=mask)  # (B, h, N, dim/h)
        logits = self.head(self.out(attended.transpose(1, 2).reshape(b, n, dim))).squeeze(-1)  # (B, N)
        language = dilate(torch.sigmoid(logits), self.grid, self.dilation)
        scores = language
        if tau_flow is not None:
            scores = torch.maximum(language, self.alpha_motion * (speed > tau_flow).to(language.dtype))
        return SaliencyOutput(logits, language, scores, scores > self.threshold)


def dilate(mask: Tensor, grid: tuple[int, int], radius: int) -> Tensor:
    """Morphological dilation of per-token scores ``(B, N)`` by ``radius`` tokens on the patch grid."""
    if radius <= 0:
        return mask
    rows, cols = grid
    grid_scores = mask.view(-1, 1, rows, cols)
    dilated = F.max_pool2d(grid_scores, kernel_size=2 * radius + 1, stride=1, padding=radius)
    return dilated.view_as(mask)


def select_tokens(scores: Tensor, selected: Tensor, max_tokens: int) -> SelectedTokens:
    """Gather the selected tokens of every sample, most salient first, at most ``max_tokens`` each.

    The width is the largest selection in the batch (capped), so a batch of small selections stays
    small; a sample that selects nothing has an all-False ``keep`` row (it then keeps its current
    tokens, which is the VLA's own action).
    """
    width = int(min(max(int(selected.sum(dim=1).max().item()), 1), max_tokens))
    ranked = torch.where(selected, scores, torch.full_like(scores, -1.0))  # scores are >= 0
    top, index = ranked.topk(width, dim=1)  # (B, width)
    return SelectedTokens(index=index, keep=top >= 0)


def gather_tokens(values: Tensor, index: Tensor) -> Tensor:
    """``values (B, N, C)`` at ``index (B, S)`` -> ``(B, S, C)``; extra leading dims of values allowed
    as ``(B, T, N, C)`` -> ``(B, T, S, C)``."""
    if values.ndim == 4:
        expanded = index[:, None, :, None].expand(-1, values.shape[1], -1, values.shape[-1])
        return values.gather(2, expanded)
    return values.gather(1, index[..., None].expand(-1, -1, values.shape[-1]))
