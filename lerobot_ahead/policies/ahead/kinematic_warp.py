"""Kinematic warp of a token grid: every token forward-splatted by its own measured displacement.

Paper: Section 4.2 (the kinematic update ``V_k = V_0 + A k dt`` the dynamics are conditioned on) and
Appendix A "Motion Estimation Details" (per-token velocity and acceleration from optical flow). The warp is
that kinematics applied to the tokens themselves, with nothing learned: the ``flow-shift`` baseline of
``benchmarks/ahead_prediction.py``; with ``--policy.predictor=kinematic_warp``, a predictor the AHEAD
policy can run in place of its world model (a diagnostic of how far the measured motion alone takes the
frozen VLA; not the paper's method); and with ``--policy.decoder_warp_proposal``, a proposal the world model's
decoder reads next to its latent (decoder.py).

Forward splatting fits motion measured at the *source* token (a backward warp would need the flow at the
destination): each token moves by ``V t + A t^2 / 2`` (px -> patches: divided by the patch size), rounded
to the nearest patch; where several land on one patch the larger displacement wins (ties: the larger grid
index); tokens that leave the grid are dropped; patches nothing lands on keep their own token. Static
tokens land on themselves, so a mover overwrites the background where it arrives and leaves its old
content where it was.
"""

from __future__ import annotations

import torch
from torch import Tensor


def displacement_patches(velocity: Tensor, acceleration: Tensor, k: int | Tensor, dt: float, patch_size: int) -> Tensor:
    """``V t + A t^2 / 2`` over ``t = k dt`` seconds, in patches: ``velocity/acceleration (B, N, 2)`` px/s, px/s^2;
    ``k`` one horizon for the batch or one per sample ``(B,)``."""
    horizon = k * dt
    if isinstance(horizon, Tensor):
        horizon = horizon.to(velocity.dtype).view(-1, 1, 1)
    return (velocity * horizon + 0.5 * acceleration * horizon**2) / patch_size


def flow_shift(
    tokens: Tensor,
    velocity: Tensor,
    acceleration: Tensor,
    k: int | Tensor,
    dt: float,
    grid: tuple[int, int],
    patch_size: int,
) -> Tensor:
    """Forward-splat every token by its own constant-acceleration displacement over ``k * dt`` seconds.

    ``tokens (B, N, d)`` row-major over ``grid = (rows, cols)``, ``velocity/acceleration (B, N, 2)`` in
    px/s, px/s^2 as ``(x right, y down)``, ``k`` one horizon or one per sample ``(B,)`` -> ``(B, N, d)``.
    """
    rows, cols = grid
    b, n, _ = tokens.shape
    if n != rows * cols:
        raise ValueError(f"{n} tokens do not fill a {rows}x{cols} grid")
    shift = displacement_patches(velocity, acceleration, k, dt, patch_size)  # (B, N, 2) in patches
    position = torch.arange(n, device=tokens.device)
    row = position // cols + torch.round(shift[..., 1]).long()
    col = position % cols + torch.round(shift[..., 0]).long()
    inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    destination = torch.where(inside, row * cols + col, torch.zeros_like(row))
    # unique priorities: larger displacement wins, ties go to the larger grid index (stable sort)
    order = torch.argsort(shift.norm(dim=-1), dim=1, stable=True)  # (B, N) sources, ascending priority
    rank = torch.empty_like(order).scatter_(1, order, position.expand(b, n).contiguous())
    priority = torch.where(inside, rank, torch.full_like(rank, -1))
    winner = torch.full((b, n), -1, dtype=torch.long, device=tokens.device)
    winner.scatter_reduce_(1, destination, priority, reduce="amax", include_self=True)
    source = order.gather(1, winner.clamp(min=0))  # (B, N) the token that lands on each patch
    moved = tokens.gather(1, source[..., None].expand_as(tokens))
    return torch.where((winner >= 0)[..., None], moved, tokens)
