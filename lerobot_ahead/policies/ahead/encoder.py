"""World-model encoder: the selected motion-enriched tokens -> a compact scene latent ``z_t``.

Paper: Section 4.2 and Appendix A "Architecture Details" (Eq. encoder: ``z_t = g_enc(v~_t^(S))`` in
``R^{d_z}``): a 4-layer transformer, 256 hidden, 8 heads, each selected token with a learnable 2-D
position embedding indexed by its (row, col) patch position. The latent is one ``d_z`` vector per
scene, read from a learned latent token that attends to the selected tokens (our reading of "compresses
... into a compact latent"; it is also what keeps the S=5 x 5-Euler-step x K_max=10 rollout within
the latency budget on a CPU, since the dynamics then runs on one vector per sample). Padded positions
of the variable-size selection are masked as keys.
"""

import torch
from torch import Tensor, nn

from lerobot_ahead.policies.minivla.transformer import Block


class GridPositionEmbedding(nn.Module):
    """Learnable row and column embeddings summed per token (Appendix A "Encoder")."""

    def __init__(self, grid: tuple[int, int], dim: int) -> None:
        super().__init__()
        self.cols = grid[1]
        self.row = nn.Embedding(grid[0], dim)
        self.col = nn.Embedding(grid[1], dim)
        nn.init.normal_(self.row.weight, std=0.02)
        nn.init.normal_(self.col.weight, std=0.02)

    def forward(self, index: Tensor) -> Tensor:
        return self.row(index // self.cols) + self.col(index % self.cols)


class SelectedTokenEncoder(nn.Module):
    """``g_enc``: (B, S, d+4) selected enriched tokens + their grid index -> ``z_t`` (B, d_z)."""

    def __init__(
        self,
        token_dim: int,
        grid: tuple[int, int],
        dim: int = 256,
        layers: int = 4,
        heads: int = 8,
        ff_dim: int = 768,
        latent_dim: int = 256,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        self.input = nn.Linear(token_dim + 4, dim)
        self.position = GridPositionEmbedding(grid, dim)
        self.latent_token = nn.Parameter(torch.randn(1, 1, dim) * 0.02)
        self.blocks = nn.ModuleList(Block(dim, heads, ff_dim, dropout, cross=False) for _ in range(layers))
        self.norm = nn.LayerNorm(dim)
        self.to_latent = nn.Linear(dim, latent_dim)
        self.latent_norm = nn.LayerNorm(latent_dim)

    def forward(self, selected: Tensor, index: Tensor, keep: Tensor) -> Tensor:
        """``selected (B, S, d+4)``, ``index (B, S)``, ``keep (B, S)`` -> ``z (B, d_z)``."""
        b = selected.shape[0]
        x = self.input(selected) + self.position(index)
        x = torch.cat([self.latent_token.expand(b, -1, -1), x], dim=1)  # the latent token is always a key
        mask = torch.cat([torch.ones(b, 1, dtype=torch.bool, device=keep.device), keep], dim=1)
        for block in self.blocks:
            x = block(x, keep=mask)
        return self.latent_norm(self.to_latent(self.norm(x[:, 0])))
