"""AHEAD's latent world model: saliency -> encoder -> flow-matching rollout with halting -> decoder.

Paper: Section 4 (the whole predict-then-act step) and Appendix A "Training Protocol" (Eq.
pretrain-loss). One action step (``predict``):

1. ``v~_t = [v_t; V/s_v; A/s_a]`` (d + 4 per token; motion scaled, see configuration_ahead);
2. saliency ``S`` (saliency.py), gathered into a padded ``(B, S_max)`` selection;
3. ``z_t = g_enc(v~_t^(S))`` (encoder.py);
4. ``n_samples`` parallel chains ``z_{t+k}^(j) ~ p(. | z_{t+k-1}^(j), V_k^(j), A)`` with
   ``V_k = V_0 + A k dt`` and per-sample velocity noise (dynamics.py), uncertainty ``u_k`` and
   halting (halting.py), realized ``K`` per sample;
5. ``g_align(g_dec(z_bar_{t+K}))`` spliced into ``v_t`` (decoder.py).

Training (``world_model_losses``), per sample with frames ``t..t+K_train`` (cached VLA tokens and
precomputed motion features):

- flow matching: for ``k = 1..K_train`` the network regresses the rectified-flow velocity towards
  the target latent ``z*_{t+k} = g_enc(v~_{t+k}^(S))`` (same selected positions, no gradient into
  the target), conditioned on ``z_t`` (k = 1, with gradient) or ``z*_{t+k-1}`` (teacher forcing;
  ``rollout_conditioning=own_samples``: the model's own chain sampled from ``z_t`` as at inference, no
  gradient) and on ``V_k`` from the kinematic update;
- reconstruction over the horizon (Eq. pretrain-loss): ``g_dec`` of the one-step flow estimate of
  ``z_{t+k}`` against the true future tokens ``v_{t+k}^(S)``; plus ``g_dec(z*_{t+k})`` for one random
  ``k`` per sample with gradient into the encoder (an auto-encoding term that keeps the latent
  informative: without it nothing stops the encoder from collapsing the flow-matching targets);
- saliency: binary cross-entropy of ``M~`` against "this token changes over the horizon" (our
  choice, configuration_ahead.saliency_change_threshold).

The sampled autoregressive rollout of Eq. pretrain-loss would back-propagate through
``K_train x euler_steps`` network calls per sample; the one-step estimate gives the same loss
target at one call per step, which is what makes CPU training feasible (our choice, documented).
Frames past the episode end (``*_is_pad``) are masked out of every term.
"""

from collections.abc import Callable
from dataclasses import dataclass

import torch
import torch.nn.functional as F  # noqa: N812
from torch import Tensor, nn

from lerobot_ahead.backbones.interface import InstructionEmbedding
from lerobot_ahead.policies.ahead.configuration_ahead import AheadConfig
from lerobot_ahead.policies.ahead.decoder import (
    FeatureAlignment,
    TokenDecoder,
    WarpProposal,
    splice,
    spliced_positions,
)
from lerobot_ahead.policies.ahead.dynamics import (
    FlowMatchingDynamics,
    RolloutStep,
    kinematic_velocity,
    velocity_noise,
)
from lerobot_ahead.policies.ahead.encoder import SelectedTokenEncoder
from lerobot_ahead.policies.ahead.halting import sample_variance
from lerobot_ahead.policies.ahead.kinematic_warp import displacement_patches, flow_shift
from lerobot_ahead.policies.ahead.onnx_runtime import onnx_rollout_step
from lerobot_ahead.policies.ahead.saliency import (
    LanguageMotionSaliency,
    SaliencyOutput,
    SelectedTokens,
    gather_tokens,
    select_tokens,
)


@dataclass
class Prediction:
    """One step's predicted grid and what people want to see about it (Section 4 diagnostics)."""

    tokens: Tensor  # (B, N, d) spliced grid for the frozen decoder
    horizon: Tensor  # (B,) realized K
    uncertainty: Tensor  # (B, k_run) u_k for the steps run
    selection: SelectedTokens
    saliency: SaliencyOutput


class AheadWorldModel(nn.Module):
    """The trained parts of AHEAD (saliency, encoder, dynamics, decoder, alignment)."""

    def __init__(
        self, config: AheadConfig, token_dim: int, instruction_dim: int, grid: tuple[int, int], patch_size: int = 16
    ) -> None:
        super().__init__()
        self.config, self.grid, self.patch_size = config, grid, patch_size
        self.saliency = LanguageMotionSaliency(
            token_dim,
            instruction_dim,
            grid,
            config.saliency_dim,
            config.saliency_heads,
            config.alpha_motion,
            config.saliency_threshold,
            config.dilation,
        )
        self.encoder = SelectedTokenEncoder(
            token_dim,
            grid,
            config.encoder_dim,
            config.encoder_layers,
            config.encoder_heads,
            config.encoder_ff_dim,
            config.latent_dim,
            config.dropout,
        )
        self.dynamics = FlowMatchingDynamics(
            config.latent_dim,
            grid,
            config.dynamics_hidden,
            config.dynamics_blocks,
            config.motion_condition_dim,
            config.flow_source,
            config.flow_source_noise,
        )
        self.decoder = TokenDecoder(
            config.latent_dim, token_dim, grid, config.decoder_hidden, config.decoder_warp_proposal
        )
        self.alignment = FeatureAlignment(token_dim, config.alignment_hidden)

    def component_parameters(self) -> dict[str, int]:
        """Trainable parameters per component (the paper's breakdown, Appendix A)."""
        parts = {
            "encoder": self.encoder,
            "dynamics": self.dynamics,
            "decoder": self.decoder,
            "saliency": self.saliency,
            "alignment": self.alignment,
        }
        return {name: sum(p.numel() for p in part.parameters()) for name, part in parts.items()}

    # ----- shared pieces -----
    def motion_features(self, velocity: Tensor, acceleration: Tensor) -> Tensor:
        return torch.cat(
            [velocity / self.config.velocity_scale_px_s, acceleration / self.config.acceleration_scale_px_s2], dim=-1
        )

    def enrich(self, tokens: Tensor, velocity: Tensor, acceleration: Tensor) -> Tensor:
        """``[v; V; A]`` per token, ``(..., N, d + 4)`` (Section 4.1)."""
        return torch.cat([tokens, self.motion_features(velocity, acceleration)], dim=-1)

    def select(
        self, tokens: Tensor, velocity: Tensor, acceleration: Tensor, instruction: InstructionEmbedding
    ) -> tuple[Tensor, SaliencyOutput, SelectedTokens]:
        enriched = self.enrich(tokens, velocity, acceleration)
        speed = velocity.norm(dim=-1)
        saliency = self.saliency(enriched, instruction, speed, self.config.tau_flow)
        # Under the |S| cap, moving tokens (above tau_flow) rank before language-only ones, so the cap
        # never crowds an independently moving object out of the prediction (Eq. motion-saliency's intent).
        rank = saliency.scores.detach()
        if self.config.tau_flow is not None:
            rank = rank + (speed > self.config.tau_flow).to(rank.dtype)
        selection = select_tokens(rank, saliency.selected, self.config.max_selected_tokens)
        return enriched, saliency, selection

    def condition(self, velocity: Tensor, acceleration: Tensor, k: int, selection: SelectedTokens) -> Tensor:
        """Pooled motion condition of step ``k`` from selected ``V_0, A (B, S, 2)``."""
        v_k = kinematic_velocity(velocity, acceleration, k, self.config.dt)
        return self.dynamics.motion(self.motion_features(v_k, acceleration), selection.index, selection.keep)

    def warp_proposal(
        self, tokens: Tensor, velocity: Tensor, acceleration: Tensor, k: int | Tensor, index: Tensor
    ) -> WarpProposal | None:
        """The decoder's :class:`WarpProposal` at ``k`` rollout steps (one, or one per sample ``(B,)``) from the
        current grid ``tokens (B, N, d)`` and its measured ``velocity/acceleration (B, N, 2)``, at ``index (B, S)``;
        None unless ``decoder_warp_proposal``."""
        if not self.config.decoder_warp_proposal:
            return None
        dt = self.config.dt
        shifted = flow_shift(tokens, velocity, acceleration, k, dt, self.grid, self.patch_size)
        moved = displacement_patches(velocity, acceleration, k, dt, self.patch_size)
        return WarpProposal(gather_tokens(shifted, index), gather_tokens(moved, index))

    def decode_tokens(
        self, latent: Tensor, z_now: Tensor, current: Tensor, index: Tensor, warp: WarpProposal | None = None
    ) -> Tensor:
        """Selected tokens ``(B, S, d)`` at the latent ``latent (B, d_z)`` (App. A Eq. decoder).

        ``decoder_difference``: ``v_t + g_dec(z_{t+k}) - g_dec(z_t)`` with ``z_now = z_t``, the change
        between two decodings added to the observed tokens, so the decoder's own reconstruction error
        cancels and ``z_{t+k} = z_t`` gives back ``v_t`` exactly (persistence); otherwise ``g_dec(z_{t+k})``.
        ``warp``: :meth:`warp_proposal` at the horizon of ``latent`` (with ``decoder_warp_proposal``); the
        decoding at ``z_t`` then reads the proposal of horizon 0 (the current tokens, nothing moved).
        """
        decoded = self.decoder(latent, current, index, warp)
        if not self.config.decoder_difference:
            return decoded
        now = None if warp is None else WarpProposal(current, torch.zeros_like(warp.displacement))
        return current + decoded - self.decoder(z_now, current, index, now)

    # ----- inference -----
    def rollout_step(self) -> Callable[..., Tensor]:
        """One rollout step (dynamics.RolloutStep): ONNX Runtime for float32 on CPU without gradients, else torch.

        ``config.dynamics_runtime`` picks; both draw the same noise and agree to float32 rounding
        (onnx_runtime.py).
        """
        weight = next(self.dynamics.parameters())
        exportable = weight.device.type == "cpu" and weight.dtype == torch.float32 and not torch.is_grad_enabled()
        if self.config.dynamics_runtime == "onnxruntime" and exportable:
            return onnx_rollout_step(self.dynamics, self.config.euler_steps)
        return RolloutStep(self.dynamics)

    def rollout_latents(
        self,
        z: Tensor,
        velocity: Tensor,
        acceleration: Tensor,
        selection: SelectedTokens,
        k_max: int,
        tau_u: float | None,
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor, Tensor]:
        """``n_samples`` autoregressive chains from ``z (B, d_z)`` with selected ``V_0, A (B, S, 2)``.

        Returns the sample-mean latents ``(B, k_run, d_z)``, the uncertainty ``u (B, k_run)`` and the
        realized horizon ``K (B,)``; the loop stops once every sample has halted.
        """
        cfg = self.config
        b, s = z.shape[0], cfg.n_samples
        chains = z.repeat_interleave(s, 0)  # (B*S, d_z): the S chains of a sample are adjacent
        v0, acc = velocity.repeat_interleave(s, 0), acceleration.repeat_interleave(s, 0)
        index, keep = selection.index.repeat_interleave(s, 0), selection.keep.repeat_interleave(s, 0)
        horizon = torch.full((b,), k_max, dtype=torch.long, device=z.device)
        halted = torch.zeros(b, dtype=torch.bool, device=z.device)
        means, uncertainty = [], []
        times = self.dynamics.euler_times(cfg.euler_steps, z)  # the same at every rollout step
        step = self.rollout_step()
        for k in range(1, k_max + 1):
            v_k = velocity_noise(kinematic_velocity(v0, acc, k, cfg.dt), cfg.velocity_noise, generator)
            noise = torch.randn(chains.shape, generator=generator, device=chains.device, dtype=chains.dtype)
            start = self.dynamics.start(chains, noise)
            chains = step(start, chains, self.motion_features(v_k, acc), index, keep, times).to(z.device)
            samples = chains.view(b, s, -1)
            means.append(samples.mean(1))
            uncertainty.append(sample_variance(samples))
            exceeded = uncertainty[-1] > tau_u if tau_u is not None else torch.zeros_like(halted)
            stop = ~halted & (exceeded | (k == k_max))
            horizon = torch.where(stop, torch.full_like(horizon, k), horizon)
            halted |= stop
            if bool(halted.all()):
                break
        return torch.stack(means, 1), torch.stack(uncertainty, 1), horizon

    @torch.no_grad()
    def predict(
        self,
        tokens: Tensor,
        velocity: Tensor,
        acceleration: Tensor,
        instruction: InstructionEmbedding,
        generator: torch.Generator | None = None,
        fixed_horizon: int | None = None,
        keep_current: Tensor | None = None,
    ) -> Prediction:
        """One predict step on ``tokens (B, N, d)``, ``velocity/acceleration (B, N, 2)`` (module docstring).

        ``keep_current (B, N)`` bool: grid positions whose current tokens the spliced grid keeps even where they
        are selected (``AheadConfig.keep_hand_tokens_radius``); the rollout still reads them.
        """
        cfg = self.config
        enriched, saliency, selection = self.select(tokens, velocity, acceleration, instruction)
        index, keep = selection.index, selection.keep
        z = self.encoder(gather_tokens(enriched, index), index, keep)  # (B, d_z)
        k_max = cfg.k_max if fixed_horizon is None else fixed_horizon
        means, uncertainty, horizon = self.rollout_latents(
            z,
            gather_tokens(velocity, index),
            gather_tokens(acceleration, index),
            selection,
            k_max,
            None if fixed_horizon is not None else cfg.tau_u,
            generator,
        )
        final = means[torch.arange(z.shape[0], device=z.device), horizon - 1]
        current = gather_tokens(tokens, index)
        warp = self.warp_proposal(tokens, velocity, acceleration, horizon, index)
        predicted = self.shrink_towards_current(
            self.alignment(self.decode_tokens(final, z, current, index, warp)), current, horizon
        )
        spliced = spliced_positions(keep, index, keep_current)
        return Prediction(splice(tokens, predicted, index, spliced), horizon, uncertainty, selection, saliency)

    def decode_future_latent(
        self,
        tokens: Tensor,
        velocity: Tensor,
        acceleration: Tensor,
        future: Tensor,
        future_motion: tuple[Tensor, Tensor],
        selection: SelectedTokens,
        horizon: Tensor,
    ) -> Tensor:
        """``g_dec`` of the encoder's latent of the real future: the selected tokens of ``future (B, N, d)``,
        enriched with ``future_motion`` (velocity, acceleration), encoded and decoded at ``horizon (B,)`` against
        the current ``tokens`` and their motion, ``(B, S, d)``, not aligned. The ceiling of any dynamics for this
        encoder and decoder (benchmarks/ahead_autoencoding_ceiling.py, with gradients to train them alone)."""
        index, keep = selection.index, selection.keep
        z_now = self.encoder(gather_tokens(self.enrich(tokens, velocity, acceleration), index), index, keep)
        z_future = self.encoder(gather_tokens(self.enrich(future, *future_motion), index), index, keep)
        warp = self.warp_proposal(tokens, velocity, acceleration, horizon, index)
        return self.decode_tokens(z_future, z_now, gather_tokens(tokens, index), index, warp)

    @torch.no_grad()
    def reconstruct_future(
        self,
        tokens: Tensor,
        velocity: Tensor,
        acceleration: Tensor,
        future: Tensor,
        selection: SelectedTokens,
        horizon: Tensor,
    ) -> Tensor:
        """What :meth:`predict` would splice if its rollout ended exactly at the latent of the real future
        (:meth:`decode_future_latent` with the current motion, which is all inference has, then aligned),
        ``(B, S, d)``: ``policy_success.py --oracle-splice-latent``, the closed-loop ceiling of any dynamics."""
        motion = (velocity, acceleration)
        return self.alignment(self.decode_future_latent(tokens, *motion, future, motion, selection, horizon))

    @torch.no_grad()
    def decoded_rollout(
        self, tokens: Tensor, velocity: Tensor, acceleration: Tensor, instruction: InstructionEmbedding, horizon: int
    ) -> tuple[Tensor, SelectedTokens]:
        """Decoded (not yet aligned) selected tokens at every step 1..horizon, ``(B, horizon, S, d)``."""
        enriched, _, selection = self.select(tokens, velocity, acceleration, instruction)
        index, keep = selection.index, selection.keep
        z = self.encoder(gather_tokens(enriched, index), index, keep)
        means, _, _ = self.rollout_latents(
            z, gather_tokens(velocity, index), gather_tokens(acceleration, index), selection, horizon, None
        )
        current = gather_tokens(tokens, index)
        decoded = [
            self.decode_tokens(
                means[:, k], z, current, index, self.warp_proposal(tokens, velocity, acceleration, k + 1, index)
            )
            for k in range(means.shape[1])
        ]
        return torch.stack(decoded, 1), selection

    @torch.no_grad()
    def aligned_rollout(
        self,
        tokens: Tensor,
        velocity: Tensor,
        acceleration: Tensor,
        instruction: InstructionEmbedding,
        horizon: int,
        generator: torch.Generator | None = None,
    ) -> tuple[Tensor, Tensor, SelectedTokens]:
        """What :meth:`predict` would splice at every step 1..horizon of one rollout without halting.

        Returns the selected tokens decoded, aligned and shrunk ``(B, horizon, S, d)``, the current selected tokens
        ``(B, S, d)`` and the selection. Step ``k`` equals ``predict(..., fixed_horizon=k)`` with the same generator
        state: both run the same rollout, whose first ``k`` steps do not depend on ``horizon``.
        """
        enriched, _, selection = self.select(tokens, velocity, acceleration, instruction)
        index, keep = selection.index, selection.keep
        z = self.encoder(gather_tokens(enriched, index), index, keep)
        means, _, _ = self.rollout_latents(
            z, gather_tokens(velocity, index), gather_tokens(acceleration, index), selection, horizon, None, generator
        )
        current = gather_tokens(tokens, index)
        steps = torch.arange(1, means.shape[1] + 1, device=z.device)
        predicted = [
            self.shrink_towards_current(
                self.alignment(
                    self.decode_tokens(
                        means[:, k - 1], z, current, index, self.warp_proposal(tokens, velocity, acceleration, k, index)
                    )
                ),
                current,
                steps[k - 1].expand(z.shape[0]),
            )
            for k in range(1, means.shape[1] + 1)
        ]
        return torch.stack(predicted, 1), current, selection

    def shrink_towards_current(self, predicted: Tensor, current: Tensor, horizon: Tensor) -> Tensor:
        """``v_t + alpha_K (predicted - v_t)`` per sample, ``alpha_K`` = ``config.prediction_shrinkage[K - 1]`` at its
        horizon ``horizon (B,)``; the prediction unchanged when no shrinkage is calibrated (the paper's).

        The least-squares blend of the prediction with persistence (``lerobot-ahead-calibrate
        --what=prediction_shrinkage`` fits ``alpha_k`` on training frames): where the predicted change of the
        selected tokens is partly noise, a share of it is closer to the true future than all of it or none.
        """
        factors = self.config.prediction_shrinkage
        if factors is None:
            return predicted
        alpha = torch.tensor(factors, dtype=predicted.dtype, device=predicted.device)[horizon - 1]
        return current + alpha[:, None, None] * (predicted - current)

    # ----- training -----
    def world_model_losses(
        self,
        tokens: Tensor,
        velocity: Tensor,
        acceleration: Tensor,
        valid: Tensor,
        instruction: InstructionEmbedding,
        sample_weight: Tensor | None = None,
        action_term: Callable[[Tensor, SelectedTokens], Tensor] | None = None,
    ) -> dict[str, Tensor]:
        """``tokens (B, T, N, d)``, ``velocity/acceleration (B, T, N, 2)`` for frames t..t+K, ``valid (B, T)``.

        ``action_term``: given the reconstruction estimates of the selected tokens ``(B, K, S, d)`` (with their
        gradient) and the selection, the action-space loss the policy adds with
        ``world_model_action_loss_weight`` (configuration_ahead.py; AheadPolicy.world_model_action_term);
        None: the paper's loss.

        ``sample_weight (B,)``: importance weights of the samples (Appendix A "Training Protocol", Phase 2:
        Stage 3's per-sequence sampling weights, sampling_weights.py), normalized here to mean 1 over the
        batch. Each term becomes a weighted mean: ``sum_b r_b sum_k m_bk l_bk / sum_b r_b sum_k m_bk``
        over the valid (``m``) steps, so a batch without padding gets ``sum_b r_b L_b / sum_b r_b`` with
        ``L_b`` the sample's own unweighted loss. Equivalence: LeRobot draws frames uniformly (episode
        ``e`` with probability ``len_e / F``); with ``r = w_e / len_e`` the expected weighted loss
        ``E_uniform[r L] / E_uniform[r]`` equals the loss expected when episodes are drawn with
        probability ``w_e / sum w`` and a frame uniformly within (the paper's "each sequence receives a
        sampling weight"); with ``r = w_e`` it is frames drawn with probability proportional to ``w_e``.
        The per-batch normalization (``sum_b r_b`` instead of the dataset-wide ``B E_uniform[r]``) makes
        this a self-normalized importance-sampling estimate: the loss keeps the unweighted scale, and its
        gradient matches the weighted-sampling one in the large-batch limit (ratio bias O(1/B)); it is
        about as noisy as a batch of ``B E[r]^2 / E[r^2]`` samples (lerobot-ahead-curriculum-weights
        reports that fraction). None: every sample counts once (the unweighted losses, unchanged).
        """
        cfg = self.config
        if sample_weight is not None:
            if sample_weight.shape != tokens.shape[:1] or not bool(
                torch.isfinite(sample_weight).all() and (sample_weight >= 0).all() and sample_weight.sum() > 0
            ):
                raise ValueError(
                    f"sample_weight must be finite, >= 0, not all 0, of shape ({tokens.shape[0]},); "
                    f"got shape {tuple(sample_weight.shape)}"
                )
            sample_weight = (sample_weight / sample_weight.mean()).to(tokens.dtype)
        horizon = tokens.shape[1] - 1
        _, saliency, selection = self.select(tokens[:, 0], velocity[:, 0], acceleration[:, 0], instruction)
        index, keep = selection.index, selection.keep
        enriched_all = self.enrich(tokens, velocity, acceleration)  # (B, T, N, d+4)
        selected = gather_tokens(enriched_all, index)  # (B, T, S, d+4)
        b, _, s_max, width = selected.shape
        z0 = self.encoder(selected[:, 0], index, keep)
        with torch.no_grad():
            future = selected[:, 1:].reshape(b * horizon, s_max, width)
            rep_index, rep_keep = index.repeat_interleave(horizon, 0), keep.repeat_interleave(horizon, 0)
            targets = self.encoder(future, rep_index, rep_keep).view(b, horizon, -1)  # z*_{t+k}
        true_tokens = gather_tokens(tokens, index)  # (B, T, S, d)
        current = true_tokens[:, 0]
        v0, acc = gather_tokens(velocity[:, 0], index), gather_tokens(acceleration[:, 0], index)
        weight = keep.unsqueeze(-1).to(tokens.dtype)  # (B, S, 1)
        denom = (weight.sum((1, 2)) * tokens.shape[-1]).clamp(min=1.0)

        def token_error(predicted: Tensor, target: Tensor) -> Tensor:
            return ((predicted - target).pow(2) * weight).sum((1, 2)) / denom  # (B,)

        fm_terms, rec_terms, estimates = [], [], []
        previous = z0
        own = cfg.rollout_conditioning == "own_samples"
        with torch.no_grad():
            times = self.dynamics.euler_times(cfg.euler_steps, z0) if own else None
        for k in range(1, horizon + 1):
            condition = self.condition(velocity_noise(v0, cfg.velocity_noise), acc, k, selection)
            fm, estimate = self.dynamics.loss(targets[:, k - 1], previous, condition)
            fm_terms.append(fm)
            warp = self.warp_proposal(tokens[:, 0], velocity[:, 0], acceleration[:, 0], k, index)
            estimates.append(self.decode_tokens(estimate, z0, current, index, warp))
            rec_terms.append(token_error(estimates[-1], true_tokens[:, k]))
            if own:  # the next step starts where this model's own sampled chain is, as in a rollout
                with torch.no_grad():
                    previous = self.dynamics.sample(previous.detach(), condition, cfg.euler_steps, times=times)
            else:
                previous = targets[:, k - 1]
        future_valid = valid[:, 1:].to(tokens.dtype)  # (B, K)
        if sample_weight is not None:
            future_valid = future_valid * sample_weight[:, None]
        count = future_valid.sum().clamp(min=1e-12)  # integer counts when unweighted: as clamp(min=1)
        flow_matching = (torch.stack(fm_terms, 1) * future_valid).sum() / count
        reconstruction = (torch.stack(rec_terms, 1) * future_valid).sum() / count

        # auto-encoding of one random future frame per sample, with gradient into the encoder
        pick = torch.randint(1, horizon + 1, (b,), device=tokens.device)
        rows = torch.arange(b, device=tokens.device)
        z_pick = self.encoder(selected[rows, pick], index, keep)
        warp = self.warp_proposal(tokens[:, 0], velocity[:, 0], acceleration[:, 0], pick, index)
        ae = token_error(self.decode_tokens(z_pick, z0, current, index, warp), true_tokens[rows, pick])
        ae_valid = valid[rows, pick].to(tokens.dtype)
        if sample_weight is not None:
            ae_valid = ae_valid * sample_weight
        autoencoding = (ae * ae_valid).sum() / ae_valid.sum().clamp(min=1e-12)

        change = (tokens[:, 1:] - tokens[:, :1]).norm(dim=-1) / tokens[:, :1].norm(dim=-1).clamp(min=1e-6)
        change = change.masked_fill(~valid[:, 1:, None], 0.0).amax(1)  # (B, N)
        target_salient = (change > cfg.saliency_change_threshold).to(tokens.dtype)
        if sample_weight is None:
            saliency_loss = F.binary_cross_entropy_with_logits(saliency.logits, target_salient)
        else:
            per_sample = F.binary_cross_entropy_with_logits(saliency.logits, target_salient, reduction="none").mean(1)
            saliency_loss = (per_sample * sample_weight).sum() / sample_weight.sum()

        total = flow_matching + reconstruction + autoencoding + cfg.saliency_loss_weight * saliency_loss
        losses = {
            "flow_matching": flow_matching,
            "reconstruction": reconstruction,
            "autoencoding": autoencoding,
            "saliency": saliency_loss,
            "selected_tokens": selection.counts.float().mean(),
        }
        if action_term is not None:
            losses["action"] = action_term(torch.stack(estimates, 1), selection)
            total = total + cfg.world_model_action_loss_weight * losses["action"]
        return {"loss": total, **losses}
