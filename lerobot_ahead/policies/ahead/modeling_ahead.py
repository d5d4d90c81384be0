"""`--policy.type=ahead`: the AHEAD predict-then-act policy around a frozen VLA.

Paper: Section 4 (method), Appendix A (details). The frozen VLA (``backbone_path``) is loaded by
reference through its adapter (:mod:`lerobot_ahead.backbones`), kept out of the module registry
(never saved, never in the optimizer, never overwritten by ``load_state_dict``), and moved along with
the policy by ``_apply``. The trained parts are :class:`AheadWorldModel`.

Training (``forward``) reads frames t..t+K_train of the cached VLA tokens (``observation.vla_tokens``,
written once by ``lerobot-ahead-cache-tokens``: the paper's Phase 1) and of the motion features
(``observation.motion.<camera>.velocity|acceleration``, ``lerobot-ahead-enrich-motion``); a dataset
without tokens but with the camera's frames is encoded on the fly (slow: 9 video frames per sample).
``stage=world_model`` trains saliency, encoder, dynamics and decoder; ``stage=alignment`` only the
alignment layer, through the frozen action decoder (Eq. alignment-loss). With
``sampling_weights_path`` (Stage 3 of the curriculum, Appendix A "Training Protocol", Phase 2) the
world-model loss is importance-weighted per sample by its episode's stored weight, looked up by the
batch's ``episode_index`` (lerobot_ahead.datasets.sampling_weights).

Inference (``select_action``): per-environment motion buffer (motion_buffer.py), frozen encoder,
world-model prediction with adaptive halting, splice, frozen action decoder; the execution mode
(retarget, open-loop, chunked replan) decides when to re-query. ``last_diagnostics`` holds, per step,
the realized K, the u_k curve, |S| and the saliency mask. An action that is not finite is never
returned: AHEAD falls back to the VLA's own action on the current tokens (logged), and raises if that
is not finite either.
"""

import logging
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import torch
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor

from lerobot_ahead.backbones.interface import BackboneError, FrozenVLABackbone, InstructionEmbedding
from lerobot_ahead.datasets.motion_features import motion_estimator_of, motion_keys
from lerobot_ahead.datasets.sampling_weights import EpisodeWeights, resolve_weights_path
from lerobot_ahead.datasets.token_cache import ADAPTERS as BACKBONE_LOADERS
from lerobot_ahead.datasets.token_cache import OBS_VLA_TOKENS, backbone_fingerprint, read_token_cache_info
from lerobot_ahead.policies.ahead.configuration_ahead import AheadConfig
from lerobot_ahead.policies.ahead.decoder import splice, spliced_positions
from lerobot_ahead.policies.ahead.kinematic_warp import flow_shift
from lerobot_ahead.policies.ahead.motion_buffer import BatchedMotionBuffer
from lerobot_ahead.policies.ahead.saliency import SelectedTokens, gather_tokens
from lerobot_ahead.policies.ahead.world_model import AheadWorldModel

EPISODE_INDEX = "episode_index"  # kept in the batch by LeRobot (processor/converters.py _COMPLEMENTARY_KEYS)
PAPER_PARAMETERS_M = {"encoder": 2.6, "dynamics": 1.1, "decoder": 0.8, "saliency": 0.3, "alignment": 0.1}


class AheadInputError(ValueError):
    """A batch or dataset AHEAD cannot use; the message names the missing piece and the command that adds it."""


def load_backbone(config: AheadConfig) -> FrozenVLABackbone:
    """The frozen VLA named by ``config.backbone_path`` through its adapter (clear errors on bad paths)."""
    if not config.backbone_path:
        raise BackboneError(
            "--policy.backbone_path is empty: give the frozen VLA's checkpoint folder or Hub id, e.g. "
            "--policy.backbone_path=checkpoints/minivla_static"
        )
    if config.backbone_adapter in BACKBONE_LOADERS:  # the adapters lerobot-ahead-cache-tokens knows, one registry
        return BACKBONE_LOADERS[config.backbone_adapter](config.backbone_path, config.backbone_revision)
    raise BackboneError(f"no adapter {config.backbone_adapter!r}")


@dataclass
class StepDiagnostics:
    """What one AHEAD step did, per environment (for people; see scripts/ahead_diagnostics.py)."""

    horizon: Tensor  # (B,) realized K
    uncertainty: Tensor  # (B, k_run) u_k
    selected: Tensor  # (B,) |S|
    saliency: Tensor  # (B, N) M
    selected_index: Tensor  # (B, S_max) grid indices of the predicted tokens
    selected_keep: Tensor  # (B, S_max) which of them are real (not padding)
    fallback: bool  # the VLA's own action was used because the prediction was not finite


class AheadPolicy(PreTrainedPolicy):
    config_class = AheadConfig
    name = "ahead"

    def __init__(self, config: AheadConfig, dataset_meta=None, **kwargs) -> None:
        super().__init__(config)
        config.validate_features()
        self.config = config
        backbone = load_backbone(config).eval()
        object.__setattr__(self, "backbone", backbone)  # frozen, outside the registry (DESIGN.md)
        grid = (backbone.grid.rows, backbone.grid.cols)
        instruction_dim = backbone.encode_instruction(["pick up the object"]).tokens.shape[-1]
        self.model = AheadWorldModel(config, backbone.token_dim, instruction_dim, grid, backbone.grid.patch_size)
        self.velocity_key, self.acceleration_key = motion_keys(config.camera_key)
        self.set_stage(config.stage)
        self._dataset_meta = dataset_meta
        self.sampling_weights: EpisodeWeights | None = None
        if dataset_meta is not None:
            check_training_dataset(config, dataset_meta, backbone)
            if config.stage == "world_model" and config.sampling_weights_path is not None:
                self.sampling_weights = load_sampling_weights(config, dataset_meta)  # fail before training starts
        self._motion = BatchedMotionBuffer(
            config.motion_estimator, config.motion_estimator_params, config.fps, backbone.grid.patch_size
        )
        self.last_diagnostics: StepDiagnostics | None = None
        self._aim_scale: tuple[Tensor, int] | None = None  # alignment_target=future_aim, read on first use
        self._tcp_std: Tensor | None = None  # still_hand_targets_cm, read on first use
        # Privileged diagnostic, never set by training or lerobot-eval: a callable giving the true future frame
        # of every environment (B, 3, H, W) in [0, 1]; its tokens replace the prediction at the selection
        # (benchmarks/policy_success.py --oracle-splice: the closed-loop ceiling of the splice itself).
        self.privileged_future_frames: Callable[[], Tensor] | None = None
        self.privileged_future_blend = 1.0  # the oracle splice's fraction of the way from the current tokens
        self.privileged_future_copy = False  # the oracle splice copies the nearest current token instead
        self.privileged_future_latent = False  # the oracle splice decodes the oracle's own latent instead
        self.reset()

    # ----- bookkeeping -----
    def _apply(self, fn, *args, **kwargs):
        super()._apply(fn, *args, **kwargs)
        self.backbone._apply(fn, *args, **kwargs)
        return self

    def train(self, mode: bool = True) -> "AheadPolicy":
        """``eval()`` also readies the inference rollout (its ONNX export, onnx_runtime.py).

        LeRobot's ``from_pretrained`` and ``lerobot-eval`` call ``eval()`` before the first episode, so
        the export (a few seconds, once per set of weights) never stalls a real-time control loop.
        """
        super().train(mode)
        if not mode and self.config.predictor == "world_model":
            with torch.no_grad():
                self.model.rollout_step()
        return self

    def set_stage(self, stage: str) -> None:
        """World-model stage trains everything but the alignment layer; alignment stage only that layer."""
        self.config.stage = stage
        for name, part in self.model.named_children():
            part.requires_grad_((name == "alignment") == (stage == "alignment"))

    def get_optim_params(self) -> list[torch.nn.Parameter]:
        return [p for p in self.model.parameters() if p.requires_grad]

    def parameter_table(self) -> list[tuple[str, int, float]]:
        """(component, our parameters, the paper's in millions) for the paper's breakdown."""
        ours = self.model.component_parameters()
        return [(name, count, PAPER_PARAMETERS_M[name]) for name, count in ours.items()]

    def reset(self) -> None:
        self._action_queue: deque[Tensor] = deque(maxlen=self.config.chunk_size)
        self._queried = False
        self._last_action: Tensor | None = None
        self._motion.reset()

    def instruction(self, batch: dict) -> InstructionEmbedding:
        tasks = batch.get("task")
        if tasks is None:
            raise AheadInputError("the batch has no `task` (instruction text); LeRobot's env and dataset provide it")
        n = self._batch_size(batch)
        instructions = [tasks] * n if isinstance(tasks, str) else list(tasks)
        return self.backbone.encode_instruction(instructions)

    def _batch_size(self, batch: dict) -> int:
        return batch[OBS_STATE].shape[0]

    # ----- training -----
    def _training_tensors(self, batch: dict) -> tuple[Tensor, Tensor, Tensor, Tensor]:
        cfg, grid = self.config, self.backbone.grid
        n = grid.num_patches
        if OBS_VLA_TOKENS in batch:
            tokens = batch[OBS_VLA_TOKENS]
            b, t = tokens.shape[:2]
            if tokens.shape[-1] != n * self.backbone.token_dim:
                raise AheadInputError(
                    f"{OBS_VLA_TOKENS} has {tokens.shape[-1]} values per frame but the backbone's grid is "
                    f"{n} x {self.backbone.token_dim}: the tokens were cached with another backbone; rerun "
                    "lerobot-ahead-cache-tokens with --backbone.path=<this policy's backbone_path>"
                )
            tokens = tokens.view(b, t, n, self.backbone.token_dim)
        elif cfg.camera_key in batch:
            frames = batch[cfg.camera_key]  # (B, T, 3, H, W)
            b, t = frames.shape[:2]
            with torch.no_grad():
                pixels = self.backbone.preprocess_images(frames.flatten(0, 1))
                tokens = self.backbone.encode_patches(pixels).view(b, t, n, -1)
        else:
            raise AheadInputError(
                f"the batch has neither {OBS_VLA_TOKENS} nor {cfg.camera_key}: cache the VLA tokens with "
                "lerobot-ahead-cache-tokens (fast) or keep the camera in the dataset"
            )
        for key in (self.velocity_key, self.acceleration_key):
            if key not in batch:
                raise AheadInputError(
                    f"the dataset has no motion feature {key}: add it with lerobot-ahead-enrich-motion "
                    "(--dataset.repo_id=<this dataset> --output.repo_id=<enriched>), then train on the output"
                )
        velocity = batch[self.velocity_key].view(b, t, n, 2)
        acceleration = batch[self.acceleration_key].view(b, t, n, 2)
        if not (torch.isfinite(velocity).all() and torch.isfinite(acceleration).all()):
            raise AheadInputError("motion features contain NaN or inf: recompute them with lerobot-ahead-enrich-motion")
        pad_key = f"{OBS_VLA_TOKENS}_is_pad" if OBS_VLA_TOKENS in batch else f"{cfg.camera_key}_is_pad"
        valid = ~batch[pad_key] if pad_key in batch else torch.ones(b, t, dtype=torch.bool, device=tokens.device)
        return tokens, velocity, acceleration, valid

    def forward(self, batch: dict) -> tuple[Tensor, dict]:
        tokens, velocity, acceleration, valid = self._training_tensors(batch)
        instruction = self.instruction(batch)
        state = batch[OBS_STATE]
        state = state if state.ndim == 3 else state[:, None].expand(-1, tokens.shape[1], -1)  # (B, T, S)
        if self.config.stage == "alignment":
            loss = self.alignment_loss(tokens, velocity, acceleration, valid, instruction, state)
            return loss, {"alignment": loss.item()}
        weight = self.sample_weight(batch)
        if self.config.still_hand_targets_cm is not None:
            valid = valid & self.hand_still(state)
        action_term = None
        if self.config.world_model_action_loss_weight > 0:

            def action_term(estimates: Tensor, selection: SelectedTokens) -> Tensor:
                return self.world_model_action_term(estimates, selection, tokens, valid, instruction, state)

        losses = self.model.world_model_losses(
            tokens, velocity, acceleration, valid, instruction, weight, action_term=action_term
        )
        return losses["loss"], {k: v.item() for k, v in losses.items() if k != "loss"}

    def hand_still(self, state: Tensor) -> Tensor:
        """``(B, T)``: whether the TCP of each frame t..t+K is within ``still_hand_targets_cm`` of its place at
        t (``state (B, T, S)`` normalized with the VLA's statistics, unnormalized here)."""
        if self._tcp_std is None:
            from lerobot_ahead.policies.ahead.processor_ahead import backbone_preprocessor, backbone_statistics

            stats = backbone_statistics(self.config, backbone_preprocessor(self.config))
            self._tcp_std = torch.as_tensor(stats[OBS_STATE]["std"], dtype=torch.float32).flatten()[:3]
        travel = ((state[..., :3] - state[:, :1, :3]) * self._tcp_std.to(state)).norm(dim=-1)
        return travel <= self.config.still_hand_targets_cm / 100.0

    def sample_weight(self, batch: dict) -> Tensor | None:
        """``(B,)`` importance weights of the batch's episodes, or None without ``sampling_weights_path``."""
        if self.config.sampling_weights_path is None:
            return None
        if self.sampling_weights is None:  # built without dataset metadata, or the stage changed since
            self.sampling_weights = load_sampling_weights(self.config, self._dataset_meta)
        if EPISODE_INDEX not in batch:
            raise AheadInputError(
                f"--policy.sampling_weights_path is set but the batch has no {EPISODE_INDEX} to look the weights up "
                "by (LeRobot's dataset provides it)"
            )
        return self.sampling_weights(batch[EPISODE_INDEX])

    def alignment_loss(
        self,
        tokens: Tensor,
        velocity: Tensor,
        acceleration: Tensor,
        valid: Tensor,
        instruction: InstructionEmbedding,
        state: Tensor,
    ) -> Tensor:
        """Eq. alignment-loss: ``|| pi(splice(g_align(v^_{t+k}))) - pi(v_{t+k}) ||^2`` for a random k per sample.

        ``state (B, T, S)``: normalized states of frames t..t+K; the prediction is decoded with the state at
        ``t`` (as at inference), the target as ``config.alignment_target`` says.
        """
        b, horizon = tokens.shape[0], tokens.shape[1] - 1
        k = torch.randint(1, horizon + 1, (b,), device=tokens.device)
        rows = torch.arange(b, device=tokens.device)
        with torch.no_grad():
            decoded, selection = self.model.decoded_rollout(
                tokens[:, 0], velocity[:, 0], acceleration[:, 0], instruction, horizon
            )  # (B, K, S, d)
        predicted = self.model.alignment(decoded[rows, k - 1])
        return self.action_error(predicted, selection.index, selection.keep, k, tokens, valid, instruction, state)

    def world_model_action_term(
        self,
        estimates: Tensor,
        selection: SelectedTokens,
        tokens: Tensor,
        valid: Tensor,
        instruction: InstructionEmbedding,
        state: Tensor,
    ) -> Tensor:
        """The world-model stage's action-space term (``world_model_action_loss_weight``, our addition):
        Eq. alignment-loss's error on the reconstruction estimates ``(B, K, S, d)`` of one random step k per
        sample, with its gradient into the world model, spliced as at inference (the hand's tokens kept current
        when ``keep_hand_tokens_radius`` is set)."""
        b, horizon = tokens.shape[0], tokens.shape[1] - 1
        k = torch.randint(1, horizon + 1, (b,), device=tokens.device)
        rows = torch.arange(b, device=tokens.device)
        hand = None
        if self.config.keep_hand_tokens_radius is not None:
            hand = self.backbone.robot_patches(state[:, 0], self.config.keep_hand_tokens_radius)
        keep = spliced_positions(selection.keep, selection.index, hand)
        predicted = estimates[rows, k - 1]
        return self.action_error(predicted, selection.index, keep, k, tokens, valid, instruction, state)

    def action_error(
        self,
        predicted: Tensor,
        index: Tensor,
        keep: Tensor,
        k: Tensor,
        tokens: Tensor,
        valid: Tensor,
        instruction: InstructionEmbedding,
        state: Tensor,
    ) -> Tensor:
        """Mean over valid samples of ``|| pi(splice(v_t, predicted)) - target ||^2`` (Eq. alignment-loss):
        ``predicted (B, S, d)`` the selected tokens for step ``k (B,)``, spliced at ``index`` where ``keep``
        into the current grid and decoded with the state at ``t``; the target chunk is the frozen decoder's
        on the real future grid (``alignment_target_actions``)."""
        rows = torch.arange(tokens.shape[0], device=tokens.device)
        with torch.no_grad():
            target = self.alignment_target_actions(tokens[rows, k], instruction, state[:, 0], state[rows, k])
        actions = self.backbone.decode_actions(splice(tokens[:, 0], predicted, index, keep), instruction, state[:, 0])
        error = (actions - target).pow(2).mean((1, 2))
        weight = valid[rows, k].to(error.dtype)
        return (error * weight).sum() / weight.sum().clamp(min=1.0)

    def alignment_target_actions(
        self, future_tokens: Tensor, instruction: InstructionEmbedding, state_now: Tensor, state_future: Tensor
    ) -> Tensor:
        """The alignment stage's target chunk (normalized, as the frozen decoder outputs it) for ``future_tokens``.

        ``current_state``: ``pi(v_{t+k}, s_t)``. ``future_aim``: ``pi(v_{t+k}, s_{t+k})``, plus for the VLA's
        relative dimensions ``(s_{t+k} - s_t) / std_action`` (raw state difference), so that the chunk, made
        absolute with ``s_t`` as at inference, is the aim the VLA had at ``t+k``: ``s_{t+k} + its relative action``.
        """
        if self.config.alignment_target == "current_state":
            return self.backbone.decode_actions(future_tokens, instruction, state_now)
        actions = self.backbone.decode_actions(future_tokens, instruction, state_future)
        scale, dims = self._future_aim_scale()
        if dims == 0:
            return actions
        shift = torch.zeros(actions.shape[0], actions.shape[-1], dtype=actions.dtype, device=actions.device)
        shift[:, :dims] = (state_future[:, :dims] - state_now[:, :dims]) * scale.to(actions)
        return actions + shift[:, None, :]

    def _future_aim_scale(self) -> tuple[Tensor, int]:
        """``mask * std_state / std_action`` over the VLA's relative action dims (read once from its preprocessor)."""
        if self._aim_scale is None:
            from lerobot_ahead.policies.ahead.processor_ahead import (
                backbone_preprocessor,
                backbone_relative_actions,
                backbone_statistics,
            )

            pipeline = backbone_preprocessor(self.config)
            relative = backbone_relative_actions(pipeline)
            if relative is None:  # absolute actions: the aim at t+k is the chunk itself
                self._aim_scale = (torch.zeros(0), 0)
            else:
                stats = backbone_statistics(self.config, pipeline)
                action_std = torch.as_tensor(stats[ACTION]["std"], dtype=torch.float32).flatten()
                state_std = torch.as_tensor(stats[OBS_STATE]["std"], dtype=torch.float32).flatten()
                mask = torch.tensor(relative._build_mask(action_std.numel()), dtype=torch.float32)
                dims = min(mask.numel(), state_std.numel())
                self._aim_scale = (mask[:dims] * state_std[:dims] / action_std[:dims].clamp(min=1e-8), dims)
        return self._aim_scale

    # ----- inference -----
    def splice_privileged_future(
        self,
        tokens: Tensor,
        selection: SelectedTokens,
        hand: Tensor | None,
        motion: tuple[Tensor, Tensor] | None = None,
        horizon: Tensor | None = None,
    ) -> Tensor:
        """The grid a perfect prediction of the selected tokens gives: the privileged future frame's tokens at
        the selection, the current ones elsewhere and, with ``keep_hand_tokens_radius``, around the hand.
        ``privileged_future_blend`` b < 1 splices ``current + b (future - current)`` instead: how close to
        perfect a prediction must come before the VLA acts on it; ``privileged_future_copy`` splices at each
        selected position the current grid's token nearest (L2) to the future one there: the best a prediction
        that only moves current tokens can do; ``privileged_future_latent`` splices the world model's decoding of
        the future tokens' own latent at ``horizon`` (world_model.reconstruct_future, with ``motion`` = the current
        velocity and acceleration): the best any dynamics can give this encoder and decoder."""
        future = self.backbone.encode_patches(self.backbone.preprocess_images(self.privileged_future_frames()))
        if future.shape != tokens.shape:
            raise AheadInputError(
                f"the privileged future frames gave tokens {tuple(future.shape)}, the observation {tuple(tokens.shape)}"
            )
        index = selection.index
        keep = spliced_positions(selection.keep, index, hand)
        if self.privileged_future_latent:
            if motion is None or horizon is None:
                raise ValueError("privileged_future_latent needs the current motion and the horizon")
            target = self.model.reconstruct_future(tokens, *motion, future, selection, horizon)
        else:
            target = gather_tokens(future, index)
        if self.privileged_future_copy:
            target = gather_tokens(tokens, torch.cdist(target, tokens).argmin(dim=-1))  # the nearest current token
        current = gather_tokens(tokens, index)
        return splice(tokens, current + self.privileged_future_blend * (target - current), index, keep)

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict, **kwargs) -> Tensor:
        """One AHEAD step on the current frame of every environment -> action chunk ``(B, chunk, A)``."""
        self.eval()
        images = batch.get(self.config.camera_key)
        if images is None:
            raise AheadInputError(f"the observation has no {self.config.camera_key}; set --policy.camera_key")
        if images.ndim == 5:  # (B, T, 3, H, W) from a windowed caller: the newest frame
            images = images[:, -1]
        velocity, acceleration = self._motion.update(images)
        instruction = self.instruction(batch)
        state = batch[OBS_STATE]
        tokens = self.backbone.encode_patches(self.backbone.preprocess_images(images))
        cfg = self.config
        hand = None
        if cfg.keep_hand_tokens_radius is not None:
            hand = self.backbone.robot_patches(state, cfg.keep_hand_tokens_radius)
        prediction = self.model.predict(
            tokens, velocity, acceleration, instruction, fixed_horizon=cfg.fixed_horizon, keep_current=hand
        )
        predicted, horizon = prediction.tokens, prediction.horizon
        if self.privileged_future_frames is not None:
            motion = (velocity, acceleration)
            predicted = self.splice_privileged_future(tokens, prediction.selection, hand, motion, horizon)
        elif cfg.predictor == "kinematic_warp":  # the diagnostic predictor (configuration_ahead.py)
            steps = cfg.fixed_horizon or cfg.k_max
            grid = self.backbone.grid
            predicted = flow_shift(
                tokens, velocity, acceleration, steps, cfg.dt, (grid.rows, grid.cols), grid.patch_size
            )
            horizon = torch.full_like(horizon, steps)
        actions = self.backbone.decode_actions(predicted, instruction, state)
        fallback = not bool(torch.isfinite(actions).all())
        if fallback:
            logging.warning("AHEAD: the predicted tokens gave a non-finite action; using the VLA's own action")
            actions = self.backbone.decode_actions(tokens, instruction, state)
            if not torch.isfinite(actions).all():
                raise FloatingPointError("the frozen VLA decoded a non-finite action from the current observation")
        selection, saliency = prediction.selection, prediction.saliency
        self.last_diagnostics = StepDiagnostics(
            horizon,
            prediction.uncertainty,
            selection.counts,
            saliency.scores,
            selection.index,
            selection.keep,
            fallback,
        )
        return actions

    def generate_model_card(self, dataset_repo_id: str, model_type: str, license, tags, cfg=None, dataset_meta=None):
        """LeRobot's card plus the backbone reference, training data, calibration and measured results."""
        card = super().generate_model_card(
            dataset_repo_id, model_type, license, tags, cfg=cfg, dataset_meta=dataset_meta
        )
        card.text = card.text + "\n\n" + ahead_card_section(self.config, dataset_repo_id)
        return card

    @torch.no_grad()
    def select_action(self, batch: dict, **kwargs) -> Tensor:
        """Retarget: every step; chunked replan: at the end of each chunk; open-loop: once per episode.

        The motion buffer sees every frame, also the steps that reuse a queued action, so velocity and
        acceleration always come from consecutive frames.
        """
        mode = self.config.execution_mode
        images = batch.get(self.config.camera_key)
        if self._action_queue and images is not None and mode != "retarget":
            self._motion.update(images if images.ndim == 4 else images[:, -1])
        elif not self._action_queue:
            if mode == "open_loop" and self._queried:
                if images is not None:
                    self._motion.update(images if images.ndim == 4 else images[:, -1])
                return self._last_action  # the chunk is done: hold its last action
            chunk = self.predict_action_chunk(batch)[:, : self.config.n_action_steps]
            self._action_queue.extend(chunk.transpose(0, 1))
            self._queried = True
        action = self._action_queue.popleft()
        self._last_action = action
        return action


MEASURED_RESULTS_FILE = "measured_results.md"


def ahead_card_section(config: AheadConfig, dataset_repo_id: str) -> str:
    """The AHEAD part of the model card: frozen backbone, data, calibration, measured results."""
    lines = [
        "## AHEAD (lerobot_ahead)",
        "",
        "A motion-aware latent world model around a frozen VLA (AHEAD, paper Section 4): the VLA is loaded by",
        "reference and never part of these weights.",
        "",
        f"- Frozen backbone: adapter `{config.backbone_adapter}`, `{config.backbone_path}`"
        + (f" @ `{config.backbone_revision}`" if config.backbone_revision else ""),
        f"- Training data: `{dataset_repo_id}` (stage `{config.stage}`)",
        f"- Calibration: tau_flow = {config.tau_flow} px/s, tau_u = {config.tau_u}",
        f"- Rollout: S = {config.n_samples} samples, {config.euler_steps} Euler steps, K_max = {config.k_max}",
        "",
    ]
    if config.pretrained_path:
        results = Path(str(config.pretrained_path)) / MEASURED_RESULTS_FILE
        if results.exists():
            lines += ["### Measured results", "", results.read_text().strip(), ""]
    return "\n".join(lines)


def load_sampling_weights(config: AheadConfig, dataset_meta=None) -> EpisodeWeights:
    """The stored weights ``config.sampling_weights_path`` names, checked against the training dataset's
    episodes when its metadata is known (a clear error naming lerobot-ahead-curriculum-weights otherwise)."""
    root = None if dataset_meta is None else dataset_meta.root
    path = resolve_weights_path(config.sampling_weights_path, root)
    lengths = None if dataset_meta is None else dataset_meta.episodes["length"]
    weights = EpisodeWeights.load(path, lengths, config.sampling_weights_normalize_length)
    logging.info("AHEAD: sampling weights of %d episodes from %s", len(weights), path)
    return weights


def check_training_dataset(config: AheadConfig, dataset_meta, backbone: FrozenVLABackbone) -> None:
    """Refuse a training dataset whose motion features are missing or whose tokens belong to another backbone."""
    features = dataset_meta.features
    velocity_key, acceleration_key = motion_keys(config.camera_key)
    missing = [k for k in (velocity_key, acceleration_key) if k not in features]
    if missing:
        raise AheadInputError(
            f"dataset {dataset_meta.repo_id} has no motion features {missing}: add them with "
            f"lerobot-ahead-enrich-motion --dataset.repo_id={dataset_meta.repo_id} --output.repo_id=<new id>"
        )
    expected = backbone.grid.num_patches * 2
    if tuple(features[velocity_key]["shape"]) != (expected,):
        raise AheadInputError(
            f"{velocity_key} has shape {features[velocity_key]['shape']} but the backbone's token grid is "
            f"{backbone.grid.rows}x{backbone.grid.cols} (expects ({expected},)): recompute the motion features "
            f"with --patch_size={backbone.grid.patch_size} --image_size={backbone.grid.image_size[0]}"
        )
    info = read_token_cache_info(dataset_meta.root) if OBS_VLA_TOKENS in features else None
    try:
        estimator = motion_estimator_of(dataset_meta.root)
        if estimator is None and info is not None and info.source_root:  # a cache made before it kept the file
            estimator = motion_estimator_of(info.source_root)
    except ValueError as error:
        raise AheadInputError(f"{error}: recompute the motion features with lerobot-ahead-enrich-motion") from error
    if estimator is not None and estimator != config.motion_estimator:
        raise AheadInputError(
            f"dataset {dataset_meta.repo_id}'s motion features were made by the {estimator!r} flow estimator, but "
            f"--policy.motion_estimator={config.motion_estimator!r} is what the policy will see at inference: train "
            f"with --policy.motion_estimator={estimator} (and its parameters), or recompute the features with "
            f"lerobot-ahead-enrich-motion --estimator={config.motion_estimator}"
        )
    if OBS_VLA_TOKENS in features:
        expected_fingerprint = backbone_fingerprint(config.backbone_path, config.backbone_revision)
        if info is not None and info.fingerprint != expected_fingerprint:
            raise AheadInputError(
                f"dataset {dataset_meta.repo_id} caches tokens of backbone {info.backbone_path!r} (fingerprint "
                f"{info.fingerprint}), not of --policy.backbone_path={config.backbone_path!r}: rerun "
                "lerobot-ahead-cache-tokens with this backbone"
            )
        if info is not None and info.adapter != config.backbone_adapter:
            raise AheadInputError(
                f"dataset {dataset_meta.repo_id} caches the {info.adapter!r} cut of the backbone, not the "
                f"--policy.backbone_adapter={config.backbone_adapter!r} one: rerun lerobot-ahead-cache-tokens with "
                f"--backbone.adapter={config.backbone_adapter}, or train with --policy.backbone_adapter={info.adapter}"
            )


__all__ = ["OBS_VLA_TOKENS", "AheadInputError", "AheadPolicy"]
