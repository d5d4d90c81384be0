"""Flow-matching latent dynamics with analytical kinematic conditioning.

Paper: Section 4.2 (Eqs. dynamics and kinematic-update), Appendix A "Alternative Architectures"
(5 Euler steps, S = 5 samples in parallel) and "Kinematic Update Derivation" (per-sample velocity
noise sigma = 0.05 |V_i|).

``z_{t+k} ~ p(z_{t+k} | z_{t+k-1}, V_k^(S), A^(S))`` with ``V_k = V_0 + A k dt``.

Time convention (conditional flow matching, rectified-flow path; tested): flow time ``tau`` runs
from 0 (noise) to 1 (data). ``x_0 ~ N(0, I)``, ``x_1 = z_{t+k}``, ``x_tau = (1 - tau) x_0 + tau x_1``;
the network regresses the constant velocity ``u = x_1 - x_0`` at ``(x_tau, tau)``; sampling
integrates ``dx/dtau = u_theta(x, tau | c)`` forward from ``tau = 0`` to 1 with ``euler_steps``
Euler steps of size ``1 / euler_steps``. ``x_tau + (1 - tau) u_theta`` is the one-step estimate of
``x_1`` (used by the reconstruction loss during training).

The source (``source``): ``noise`` (the paper's "a continuous normalizing flow from noise", Appendix A
"Alternative Architectures") draws ``x_0 ~ N(0, I)``; ``previous_latent`` (our option, a data-dependent
coupling of conditional flow matching) starts each step's flow at the previous latent with a little
noise, ``x_0 = z_{t+k-1} + source_noise * eps``, so the flow only has to carry the latent's *change*: a
field that has learned nothing keeps the scene where it is (persistence, up to the source noise) instead
of landing on an arbitrary sample, which is what a small in-domain run needs to predict the first steps at
least as well as copying the current tokens (docs/ahead.md, "Prediction quality"). The time convention
is the same for both sources.

The motion condition: each selected token's ``[V_k; A]`` (scaled) plus its grid position goes
through a per-token MLP, then masked mean and max pooling over the selection give one condition
vector per sample (the latent is one vector per scene, see encoder.py).
"""

import math

import torch
from torch import Tensor, nn

from lerobot_ahead.policies.ahead.configuration_ahead import FLOW_SOURCES
from lerobot_ahead.policies.ahead.encoder import GridPositionEmbedding


def kinematic_velocity(velocity: Tensor, acceleration: Tensor, k: int | Tensor, dt: float) -> Tensor:
    """Eq. kinematic-update: ``V_k = V_0 + A k dt`` (px/s, px/s^2, seconds)."""
    if isinstance(k, Tensor):
        k = k.to(velocity.dtype).view(-1, *([1] * (velocity.ndim - 1)))
    return velocity + acceleration * k * dt


def velocity_noise(velocity: Tensor, sigma: float, generator: torch.Generator | None = None) -> Tensor:
    """``V + sigma |V| eps`` per token (Appendix A): samples diverge where the future is velocity-sensitive."""
    if sigma <= 0:
        return velocity
    speed = velocity.norm(dim=-1, keepdim=True)
    eps = torch.randn(velocity.shape, generator=generator, device=velocity.device, dtype=velocity.dtype)
    return velocity + sigma * speed * eps


class TimeEmbedding(nn.Module):
    """Sinusoidal features of the flow time ``tau`` in [0, 1], then an MLP."""

    def __init__(self, dim: int = 64) -> None:
        super().__init__()
        self.dim = dim
        self.mlp = nn.Sequential(nn.Linear(dim, dim), nn.GELU(), nn.Linear(dim, dim))

    def forward(self, tau: Tensor) -> Tensor:
        half = self.dim // 2
        freqs = torch.exp(-math.log(1000.0) * torch.arange(half, device=tau.device, dtype=tau.dtype) / half)
        angles = tau[:, None] * 1000.0 * freqs[None]
        return self.mlp(torch.cat([angles.sin(), angles.cos()], dim=-1))


class MotionCondition(nn.Module):
    """Per-token ``[V_k; A]`` + position -> pooled condition vector (module docstring)."""

    def __init__(self, grid: tuple[int, int], dim: int = 64) -> None:
        super().__init__()
        self.position = GridPositionEmbedding(grid, dim)
        self.token = nn.Sequential(nn.Linear(4, dim), nn.GELU(), nn.Linear(dim, dim))
        self.out = nn.Linear(2 * dim, dim)

    def forward(self, motion: Tensor, index: Tensor, keep: Tensor) -> Tensor:
        """``motion (B, S, 4)`` scaled ``[V_k; A]``, ``index/keep (B, S)`` -> ``(B, dim)``."""
        h = self.token(motion) + self.position(index)  # (B, S, dim)
        weight = keep.unsqueeze(-1).to(h.dtype)
        mean = (h * weight).sum(1) / weight.sum(1).clamp(min=1.0)
        peak = h.masked_fill(~keep.unsqueeze(-1), -1e4).amax(1)
        peak = torch.where(keep.any(1, keepdim=True), peak, torch.zeros_like(peak))
        return self.out(torch.cat([mean, peak], dim=-1))


class ResidualBlock(nn.Module):
    def __init__(self, dim: int) -> None:
        super().__init__()
        self.net = nn.Sequential(nn.LayerNorm(dim), nn.Linear(dim, dim), nn.GELU(), nn.Linear(dim, dim))

    def forward(self, x: Tensor) -> Tensor:
        return x + self.net(x)


class FlowMatchingDynamics(nn.Module):
    """The velocity field ``u_theta(x_tau, tau | z_prev, motion)`` and its Euler sampler."""

    def __init__(
        self,
        latent_dim: int,
        grid: tuple[int, int],
        hidden: int = 384,
        blocks: int = 2,
        condition_dim: int = 64,
        source: str = "noise",
        source_noise: float = 0.1,
    ) -> None:
        super().__init__()
        if source not in FLOW_SOURCES:
            raise ValueError(f"flow source {source!r} is not known; valid: {', '.join(FLOW_SOURCES)}")
        self.latent_dim, self.source, self.source_noise = latent_dim, source, source_noise
        self.motion = MotionCondition(grid, condition_dim)
        self.time = TimeEmbedding(condition_dim)
        # the input layer, split by what changes when: x every Euler step, tau per Euler index (the same
        # grid at every rollout step), the previous latent and motion condition once per rollout step
        self.input_x = nn.Linear(latent_dim, hidden)
        self.input_context = nn.Linear(latent_dim + condition_dim, hidden, bias=False)
        self.input_time = nn.Linear(condition_dim, hidden, bias=False)
        self.blocks = nn.Sequential(*(ResidualBlock(hidden) for _ in range(blocks)))
        self.output = nn.Sequential(nn.LayerNorm(hidden), nn.Linear(hidden, latent_dim))

    def context(self, previous: Tensor, condition: Tensor) -> Tensor:
        """The part of the first layer that depends on the previous latent and the motion condition."""
        return self.input_context(torch.cat([previous, condition], dim=-1))

    def velocity(
        self,
        x: Tensor,
        tau: Tensor,
        previous: Tensor | None,
        condition: Tensor | None,
        context: Tensor | None = None,
        time: Tensor | None = None,
    ) -> Tensor:
        """``u_theta`` at ``x (B, d_z)`` and flow time ``tau (B,)``; ``context``/``time`` may be precomputed."""
        context = self.context(previous, condition) if context is None else context
        time = self.input_time(self.time(tau)) if time is None else time
        return self.output(self.blocks(self.input_x(x) + context + time))

    def euler_times(self, steps: int, like: Tensor) -> Tensor:
        """The time part of the first layer at the ``steps`` Euler times ``tau = i / steps``: ``(steps, hidden)``.

        The same for every sample and every rollout step, so a rollout computes it once.
        """
        taus = torch.arange(steps, device=like.device, dtype=like.dtype) * (1.0 / steps)
        return self.input_time(self.time(taus))

    def start(self, previous: Tensor, noise: Tensor) -> Tensor:
        """``x_0`` of one rollout step from standard-normal ``noise`` (module docstring, "The source")."""
        if self.source == "noise":
            return noise
        return previous + self.source_noise * noise

    def sample(
        self,
        previous: Tensor,
        condition: Tensor,
        steps: int,
        generator: torch.Generator | None = None,
        times: Tensor | None = None,
    ) -> Tensor:
        """Integrate from the source at ``tau = 0`` to a sample at ``tau = 1`` with ``steps`` Euler steps.

        ``times``: :meth:`euler_times` for these ``steps``, when the caller already has it.
        """
        noise = torch.randn(previous.shape, generator=generator, device=previous.device, dtype=previous.dtype)
        x = self.start(previous, noise)
        times = self.euler_times(steps, x) if times is None else times  # (steps, hidden), shared by the batch
        return self.integrate(x, self.context(previous, condition), times)

    def integrate(self, start: Tensor, context: Tensor, times: Tensor) -> Tensor:
        """Euler steps ``x <- x + u_theta(x, tau_i) / steps`` from ``start`` (:meth:`start`) at ``tau = 0`` to 1.

        ``context``: :meth:`context` of the batch; ``times (steps, hidden)``: :meth:`euler_times`, whose
        length is the number of Euler steps.
        """
        x, steps = start, times.shape[0]
        h = 1.0 / steps
        taus = torch.arange(steps, device=x.device, dtype=x.dtype) * h
        for step in range(steps):
            tau = taus[step].expand(x.shape[0])
            x = x + h * self.velocity(x, tau, None, None, context=context, time=times[step])
        return x

    def loss(self, target: Tensor, previous: Tensor, condition: Tensor) -> tuple[Tensor, Tensor]:
        """Conditional flow-matching loss per sample ``(B,)`` and the one-step estimate of ``x_1``.

        With the ``previous_latent`` source the flow starts at ``previous`` without gradient (the
        condition still carries it): the encoder is shaped by what it must predict, not by where the
        flow starts.
        """
        noise = self.start(previous.detach(), torch.randn_like(target))
        tau = torch.rand(target.shape[0], device=target.device, dtype=target.dtype)
        x_tau = (1 - tau[:, None]) * noise + tau[:, None] * target
        predicted = self.velocity(x_tau, tau, previous, condition)
        loss = (predicted - (target - noise)).pow(2).mean(-1)
        return loss, x_tau + (1 - tau[:, None]) * predicted


class RolloutStep(nn.Module):
    """One autoregressive rollout step, its start given: motion condition -> context -> Euler integration.

    ``forward(start, previous, motion, index, keep, times)``: ``start`` (the flow's ``x_0``,
    :meth:`FlowMatchingDynamics.start`), ``previous (B, d_z)``, ``motion
    (B, S, 4)`` scaled ``[V_k; A]`` of the selected tokens, ``index (B, S)`` long, ``keep (B, S)`` bool,
    ``times`` :meth:`FlowMatchingDynamics.euler_times` -> the next latent ``(B, d_z)``. The start is an
    input so that the torch and the ONNX Runtime executions of this module (onnx_runtime.py) draw the
    same random stream from the caller's generator.
    """

    def __init__(self, dynamics: FlowMatchingDynamics) -> None:
        super().__init__()
        self.dynamics = dynamics

    def forward(
        self, start: Tensor, previous: Tensor, motion: Tensor, index: Tensor, keep: Tensor, times: Tensor
    ) -> Tensor:
        condition = self.dynamics.motion(motion, index, keep)
        return self.dynamics.integrate(start, self.dynamics.context(previous, condition), times)
