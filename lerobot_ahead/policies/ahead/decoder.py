"""From the predicted latent back to the frozen VLA's token grid.

Paper: Appendix A "Architecture Details" (Eqs. decoder and grid-reassembly) and "Feature Alignment
Layer" (Eq. alignment-loss).

- :class:`TokenDecoder` (``g_dec``): an MLP that reconstructs each selected token from the latent
  ``z_{t+k}`` and the token's grid position. It also reads the token's current value ``v_t[i]`` and
  predicts the change (residual form; our choice: with one latent vector per scene, asking the MLP to
  regenerate every detail of 30-60 tokens from ``z`` alone would blur them, and the static part of a
  selected token is already known).
- :class:`FeatureAlignment` (``g_align``): per-token two-layer MLP with GELU and a residual; the
  last layer starts at zero, so an untrained alignment is the identity.
- :func:`splice`: Eq. grid-reassembly, predicted tokens at the selected positions, the current
  observation's tokens everywhere else.
"""

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from lerobot_ahead.policies.ahead.encoder import GridPositionEmbedding


@dataclass
class WarpProposal:
    """What the kinematic warp says about each selected token at one horizon (``decoder_warp_proposal``):
    ``tokens (B, S, d)`` the grid forward-splatted by the measured motion (kinematic_warp.flow_shift) at the
    token's position, ``displacement (B, S, 2)`` the token's own displacement in patches (x, y)."""

    tokens: Tensor
    displacement: Tensor


class TokenDecoder(nn.Module):
    """``g_dec`` (module docstring); with ``warp_proposal`` (our addition, ``--policy.decoder_warp_proposal``) each
    token's MLP also reads :class:`WarpProposal`: what the measured motion would carry to it, and how far its
    own content moves. Why: with one latent per scene, which patch the object's appearance arrives at must
    otherwise be decoded from the latent alone, and the world models of docs/ahead.md came out at persistence's
    level; the proposal hands each patch the candidate, the latent decides how much of it to take."""

    def __init__(
        self, latent_dim: int, token_dim: int, grid: tuple[int, int], hidden: int = 512, warp_proposal: bool = False
    ) -> None:
        super().__init__()
        position_dim = 64
        self.warp_proposal = warp_proposal
        self.position = GridPositionEmbedding(grid, position_dim)
        self.token_norm = nn.LayerNorm(token_dim)
        extra = token_dim + 2 if warp_proposal else 0
        if warp_proposal:
            self.proposal_norm = nn.LayerNorm(token_dim)
        self.net = nn.Sequential(
            nn.Linear(latent_dim + position_dim + token_dim + extra, hidden),
            nn.GELU(),
            nn.Linear(hidden, hidden),
            nn.GELU(),
            nn.Linear(hidden, token_dim),
        )

    def forward(self, latent: Tensor, current: Tensor, index: Tensor, warp: WarpProposal | None = None) -> Tensor:
        """``latent (B, d_z)``, current selected tokens ``(B, S, d)``, ``index (B, S)`` -> ``(B, S, d)``."""
        z = latent[:, None, :].expand(-1, current.shape[1], -1)
        parts = [z, self.position(index), self.token_norm(current)]
        if self.warp_proposal:
            if warp is None:
                raise ValueError("this decoder reads a warp proposal (decoder_warp_proposal=true): pass warp")
            parts += [self.proposal_norm(warp.tokens), warp.displacement]
        return current + self.net(torch.cat(parts, dim=-1))


class FeatureAlignment(nn.Module):
    def __init__(self, token_dim: int, hidden: int = 256) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.Linear(token_dim, hidden), nn.GELU(), nn.Linear(hidden, token_dim))
        nn.init.zeros_(self.net[-1].weight)
        nn.init.zeros_(self.net[-1].bias)

    def forward(self, tokens: Tensor) -> Tensor:
        return tokens + self.net(tokens)


def spliced_positions(keep: Tensor, index: Tensor, keep_current: Tensor | None) -> Tensor:
    """``keep (B, S)`` without the selected tokens at grid positions ``keep_current (B, N)`` marks (the hand's,
    ``keep_hand_tokens_radius``), which the spliced grid keeps at their current value; None: ``keep``."""
    return keep if keep_current is None else keep & ~keep_current.gather(1, index)


def splice(current: Tensor, predicted: Tensor, index: Tensor, keep: Tensor) -> Tensor:
    """Eq. grid-reassembly: ``current (B, N, d)`` with ``predicted (B, S, d)`` written at ``index`` where ``keep``."""
    values = torch.where(keep[..., None], predicted, current.gather(1, index[..., None].expand_as(predicted)))
    return current.scatter(1, index[..., None].expand_as(values), values)
