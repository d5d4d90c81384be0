"""Pre-norm transformer blocks for `minivla`, written out so one code path runs in every mode.

PyTorch's ``nn.TransformerEncoderLayer`` switches to a fused "fast path" when no parameter needs
gradients, which changes the floating-point result; a frozen copy of the VLA would then decode
slightly different actions than the trainable original, and the splice identity (paper Section 3:
decoding the VLA's own tokens reproduces its action) would fail. These blocks always use
``F.scaled_dot_product_attention``.
"""

import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn


class Attention(nn.Module):
    """Multi-head attention of ``x`` (B, T, d) over ``context`` (B, S, d); ``keep`` (B, S) masks keys."""

    def __init__(self, dim: int, heads: int, dropout: float) -> None:
        super().__init__()
        self.heads, self.dropout = heads, dropout
        self.q = nn.Linear(dim, dim)
        self.kv = nn.Linear(dim, 2 * dim)
        self.out = nn.Linear(dim, dim)

    def forward(self, x: Tensor, context: Tensor, keep: Tensor | None = None) -> Tensor:
        b, t, d = x.shape
        q = self.q(x).view(b, t, self.heads, d // self.heads).transpose(1, 2)  # (B, h, T, d/h)
        k, v = self.kv(context).view(b, context.shape[1], 2, self.heads, d // self.heads).permute(2, 0, 3, 1, 4)
        mask = None if keep is None else keep[:, None, None, :]  # (B, 1, 1, S)
        y = F.scaled_dot_product_attention(q, k, v, attn_mask=mask, dropout_p=self.dropout if self.training else 0.0)
        return self.out(y.transpose(1, 2).reshape(b, t, d))


class Block(nn.Module):
    """Pre-norm block: self-attention, optional cross-attention to a memory, GELU MLP."""

    def __init__(
        self, dim: int, heads: int, ff_dim: int, dropout: float, cross: bool, attention_dropout: float | None = None
    ) -> None:
        """``attention_dropout`` drops attention probabilities (None: ``dropout``); ``dropout`` the residuals."""
        super().__init__()
        attention_dropout = dropout if attention_dropout is None else attention_dropout
        self.norm1, self.self_attn = nn.LayerNorm(dim), Attention(dim, heads, attention_dropout)
        self.cross_attn = Attention(dim, heads, attention_dropout) if cross else None
        self.norm2 = nn.LayerNorm(dim) if cross else None
        self.norm3 = nn.LayerNorm(dim)
        self.mlp = nn.Sequential(nn.Linear(dim, ff_dim), nn.GELU(), nn.Linear(ff_dim, dim))
        self.drop = nn.Dropout(dropout)

    def forward(
        self, x: Tensor, memory: Tensor | None = None, memory_keep: Tensor | None = None, keep: Tensor | None = None
    ) -> Tensor:
        """``keep`` (B, T) masks padded positions of ``x`` as keys of the self-attention."""
        h = self.norm1(x)
        x = x + self.drop(self.self_attn(h, h, keep))
        if self.cross_attn is not None:
            x = x + self.drop(self.cross_attn(self.norm2(x), memory, memory_keep))
        return x + self.drop(self.mlp(self.norm3(x)))
