"""Adaptive horizon halting from the spread of the parallel flow-matching samples.

Paper: Section 4.3 (Eq. variance). The S samples drawn at each rollout step give a scene-level
uncertainty ``u_k``; the rollout stops at the first ``k`` with ``u_k > tau_u`` (that step's
prediction is used, as the paper states: "halts at the first step K satisfying u_{t+K} > tau_u"),
else at ``K_max``.

Our latent is one ``d_z`` vector per scene (encoder.py), so Eq. variance's sum over selected tokens
has one term: ``u_k = 1/S sum_j ||z^(j) - z_bar||^2 / d_z`` (divided by ``d_z`` so that ``tau_u``
does not depend on the latent width). ``tau_u`` is calibrated as the 90th percentile of ``u`` on the
training set (``lerobot-ahead-calibrate``).
"""

import torch
from torch import Tensor


def sample_variance(samples: Tensor) -> Tensor:
    """``samples (B, S, d_z)`` -> ``u (B,)``: mean over samples of the squared distance to their mean, per dim."""
    mean = samples.mean(dim=1, keepdim=True)
    return (samples - mean).pow(2).sum(-1).mean(1) / samples.shape[-1]


def halting_horizon(uncertainty: Tensor, tau_u: float | None, k_max: int) -> Tensor:
    """``uncertainty (B, k)`` for steps 1..k -> realized ``K (B,)`` (1-based); ``tau_u=None`` -> ``K_max``."""
    batch, steps = uncertainty.shape
    if tau_u is None:
        return torch.full((batch,), min(k_max, steps), dtype=torch.long, device=uncertainty.device)
    exceeded = uncertainty > tau_u
    never = torch.full((batch,), k_max, dtype=torch.long, device=uncertainty.device)
    first = torch.where(exceeded.any(1), exceeded.float().argmax(1) + 1, never)
    return first.clamp(max=k_max)
