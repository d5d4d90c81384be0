"""Configuration of the AHEAD policy (`--policy.type=ahead`).

Paper: Section 4 and Appendix A; every default is the paper's (Table "hyperparameters", Appendix A
"Architecture Details", "Language-and-Motion Saliency Details", "Kinematic Update Derivation").
Where the paper is silent the choice is written next to the field and kept configurable.

AHEAD wraps a frozen VLA (``backbone_path``, loaded by reference, never copied into the checkpoint)
with a small latent world model: language-and-motion saliency selects tokens, a transformer encoder
compresses them into a latent, conditional flow matching rolls the latent forward under kinematic
conditioning with adaptive halting, and an MLP decoder plus a per-token alignment layer give the
future tokens that are spliced into the grid for the frozen action decoder.
"""

import math
from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim.optimizers import AdamWConfig
from lerobot.optim.schedulers import CosineDecayWithWarmupSchedulerConfig

BACKBONE_ADAPTERS = ("minivla", "minivla_stem")
STAGES = ("world_model", "alignment")
EXECUTION_MODES = ("retarget", "open_loop", "chunked_replan")
ALIGNMENT_TARGETS = ("current_state", "future_aim")
PREDICTORS = ("world_model", "kinematic_warp")
DYNAMICS_RUNTIMES = ("onnxruntime", "torch")
FLOW_SOURCES = ("noise", "previous_latent")
ROLLOUT_CONDITIONINGS = ("teacher", "own_samples")


@PreTrainedConfig.register_subclass("ahead")
@dataclass
class AheadConfig(PreTrainedConfig):
    """Attributes (paper defaults unless noted):

    backbone_path: the frozen VLA, a local checkpoint folder or a Hub repo id (by reference).
    backbone_adapter: which :class:`FrozenVLABackbone` adapter loads it: ``minivla`` (tokens after its vision
        encoder) or ``minivla_stem`` (the same VLA cut after its convolutional stem, local tokens; minivla_adapter.py).
    backbone_revision: Hub revision of the backbone.
    camera_key: the fixed third-person camera the VLA reads.
    stage: ``world_model`` (encoder, dynamics, decoder, saliency: flow matching + reconstruction,
        Eq. pretrain-loss) or ``alignment`` (alignment layer only, through the frozen decoder, Eq.
        alignment-loss). The two are trained separately (Appendix A "Feature Alignment Layer").
    motion_estimator / motion_estimator_params: flow at inference (DIS on CPU; the paper's RAFT is
        the GPU option, see lerobot_ahead.motion).
    velocity_scale_px_s / acceleration_scale_px_s2: divide V and A before they are concatenated to a
        token (our choice: px/s values of order 10-100 would otherwise swamp unit-scale tokens).
    alpha_motion, saliency_threshold, dilation: Eq. motion-saliency (0.5, 0.2, 1 token).
    tau_flow: px/s, 99th percentile of per-token |V| on static scenes (``lerobot-ahead-calibrate``).
    max_selected_tokens: compute bound on |S| (the paper reports 30-60 selected of 196; ours keeps
        the most salient ones if more pass the threshold).
    saliency_change_threshold: training target of the saliency head (our choice; the paper does not
        say how the cross-attention is supervised): a token is salient if its VLA token changes by
        more than this fraction of its norm somewhere over the training horizon.
    encoder_*: 4 layers, 256 hidden, 8 heads; latent_dim d_z = 256.
    dynamics_hidden / dynamics_blocks / motion_condition_dim: flow-matching network size.
    euler_steps, n_samples, k_max, k_train: 5, 5, 10, 8.
    velocity_noise: sigma = 0.05 |V_i| per sample (Appendix A "Kinematic Update Derivation").
    flow_source: where each rollout step's flow starts (dynamics.py, "The source"): ``noise`` (the default, the
        paper's flow from N(0, I)) or ``previous_latent`` (our option: the previous latent plus
        ``flow_source_noise`` times N(0, I), so an unlearned field predicts persistence).
    rollout_conditioning: what the world-model stage conditions step ``k + 1`` of the training horizon on
        (world_model.py): ``teacher`` (the default) the encoder's latent of the true frame ``t + k``;
        ``own_samples`` (our option) the model's own sampled chain, integrated as at inference without
        gradient, so training sees the drift a rollout accumulates and learns to pull it back (exposure bias).
    dynamics_runtime: ``onnxruntime`` (the default) or ``torch``: what executes the inference rollout on CPU
        (onnx_runtime.py; the rollout 3.6x faster here, equal to float32 rounding). Training, CUDA and
        non-float32 weights always run torch.
    tau_u: 90th percentile of the rollout uncertainty on the training set (``lerobot-ahead-calibrate``).
    predictor: ``world_model`` (the default, the paper's method) or ``kinematic_warp``, a diagnostic with nothing
        learned: the frozen decoder is given the whole current grid with every token forward-splatted by its
        own measured displacement over ``fixed_horizon`` (else K_max) steps (kinematic_warp.py, the prediction
        benchmark's flow-shift baseline); how far the measured motion alone takes the VLA.
    fixed_horizon: None (the default): adaptive halting. K: roll out exactly K steps, no halting (the
        paper's "Fixed horizon K" ablation, Table ablations-summary).
    decoder_hidden, alignment_hidden: MLP widths.
    alignment_target: what the alignment stage's action target (Eq. alignment-loss) decodes the real future
        tokens ``v_{t+k}`` with (the paper's decoder reads no proprioception; ours does, so the state is our
        choice): ``current_state`` (default) the state at ``t``; ``future_aim`` the state at ``t+k``, and for a
        VLA with relative actions the aim re-expressed relative to the state at ``t`` (``v_{t+k}``'s hand and
        ``s_{t+k}`` agree, as in the VLA's training; AheadPolicy.alignment_target_actions).
    decoder_difference: decode the predicted tokens as ``v_t + g_dec(z_{t+k}) - g_dec(z_t)`` (our choice
        where the paper is silent; ``AheadWorldModel.decode_tokens``): the decoder's reconstruction
        error cancels, so small horizons cannot fall behind persistence through it. False (the default,
        as checkpoints trained before it was added): ``g_dec(z_{t+k})``.
    decoder_warp_proposal: False (the default, the paper's decoder). True (our addition): the decoder also reads,
        per selected token and horizon, the current grid forward-splatted by the measured motion at that token
        and the token's own displacement in patches (decoder.WarpProposal, kinematic_warp.flow_shift), so where
        the moving object's appearance lands is proposed by the motion rather than decoded from the one latent.
    keep_hand_tokens_radius: None (the default, the paper's splice): every selected token is replaced by its
        prediction. R (our addition): the spliced grid keeps the current tokens within R patches of where the
        robot's hand is in the image (the TCP from the state through the camera calibration, the backbone's
        ``robot_patches``), so a VLA that reads the object relative to its hand in the image is not shown a
        hand the world model moved as the demonstrations' arm would have (docs/ahead.md, "Flow from the previous
        latent").
    world_model_action_loss_weight: 0 (the default, the paper's pretraining loss, Eq. pretrain-loss). W > 0 (our
        addition): the world-model stage adds W times an action-space term, Eq. alignment-loss's error with
        its gradient into the world model: the frozen VLA's action chunk on the grid spliced with the
        reconstruction estimate of one random step k per sample (the hand's tokens kept current as at
        inference when ``keep_hand_tokens_radius`` is set) against its chunk on the real future grid
        (``alignment_target``). Token MSE does not weigh the errors the VLA reads (docs/ahead.md, "A world
        model on hand-held futures": a prediction closer to the future than persistence in MSE that the
        VLA reads worse than the current frame).
    still_hand_targets_cm: None (the default: every future frame is a target). C (our addition, world-model
        stage): future steps whose TCP (the state's first three entries) is more than C cm from where it was
        at ``t`` are left out of every term, as padding is, so the world model learns only futures with the
        hand where it is: the picture the ceiling rewards (docs/ahead.md, "A world model on hand-held
        futures"; meant for recordings with ``--expert_hold_after_s``).
    prediction_shrinkage: None (the default, the paper's prediction). K_max factors ``alpha_k`` in [0, 1] (our
        addition, fitted after training on training frames by ``lerobot-ahead-calibrate --what=prediction_shrinkage``
        and written into the checkpoint): the selected tokens a rollout of ``k`` steps predicts are spliced as
        ``v_t + alpha_k (v^_{t+k} - v_t)``, the least-squares blend of the prediction with persistence at that
        horizon (``AheadWorldModel.shrink_towards_current``; docs/ahead.md, "Shrinkage towards persistence").
        Training never applies it.
    execution_mode: ``retarget`` (re-query every step, execute the first action), ``open_loop``
        (execute the whole chunk), ``chunked_replan`` (execute the chunk, re-query at its end).
    fps: control rate of the data and the env.
    rollout_stride: control steps per world-model rollout step (our addition; the paper's is 1). The
        kinematic update's ``dt`` is ``rollout_stride / fps`` and training asks for frames t, t+s, ...,
        t+K_train*s, so K_max steps reach ``K_max * s`` frames ahead: for a VLA that needs more lead than
        K_max = 10 frames (0.33 s at 30 Hz) give. The embedded one needs about 0.75 s at 20 cm/s, measured
        with a perfect prediction (``benchmarks/policy_success.py --oracle-object-lead-s``, docs/ahead.md).
    sampling_weights_path: Stage 3's per-sequence sampling weights (Appendix A "Training Protocol",
        Phase 2: feature-distance factor 1-5 x source factor 1/3), the table written once by
        ``lerobot-ahead-curriculum-weights``; None (default): every frame counts the same. A relative
        path is inside the training dataset's root, so ``meta/lerobot_ahead_sampling_weights.parquet``
        is the command's default output. Used by the world-model stage only. Departure: lerobot-train
        cannot sample by weight (its sampler is fixed), so the loss is importance-weighted instead
        (``AheadWorldModel.world_model_losses`` states what that is equivalent to). A fine-tuning run
        from a checkpoint trained with weights inherits this field: set it to null there.
    sampling_weights_normalize_length: True (the paper's unit is the sequence): an episode's weight is
        its probability of being drawn whatever its length, i.e. a frame's importance is weight / length;
        False: a frame's importance is its episode's weight (long episodes count more, as in uniform
        frame sampling).
    """

    # Frozen VLA
    backbone_path: str = ""
    backbone_adapter: str = "minivla"
    backbone_revision: str | None = None
    camera_key: str = "observation.images.front"
    stage: str = "world_model"

    # Inputs / outputs
    n_obs_steps: int = 1
    chunk_size: int = 8
    n_action_steps: int = 1
    execution_mode: str = "retarget"
    fps: float = 30.0
    rollout_stride: int = 1
    # IDENTITY throughout: the frozen VLA's own state/action statistics are applied by processor_ahead's
    # ahead_vla_(un)normalizer steps, whatever lerobot-train writes into LeRobot's standard steps; tokens
    # and motion are read raw (the world model works in the VLA's feature space, Section 4.2).
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,
            "STATE": NormalizationMode.IDENTITY,
            "ACTION": NormalizationMode.IDENTITY,
        }
    )

    # Motion (Section 4.1, Appendix A "Motion Estimation Details")
    motion_estimator: str = "dis"
    motion_estimator_params: dict = field(default_factory=lambda: {"preset": "fast"})
    velocity_scale_px_s: float = 100.0
    acceleration_scale_px_s2: float = 1000.0

    # Saliency (Section 4.1, Eq. motion-saliency; Appendix A)
    saliency_dim: int = 128
    saliency_heads: int = 4
    alpha_motion: float = 0.5
    saliency_threshold: float = 0.2
    dilation: int = 1
    tau_flow: float | None = None
    max_selected_tokens: int = 64
    saliency_change_threshold: float = 0.05

    # Encoder (Appendix A "Architecture Details", Eq. encoder)
    encoder_layers: int = 4
    encoder_dim: int = 256
    encoder_heads: int = 8
    encoder_ff_dim: int = 768
    latent_dim: int = 256

    # Flow-matching dynamics (Section 4.2, Eqs. dynamics and kinematic-update)
    dynamics_hidden: int = 384
    dynamics_blocks: int = 2
    motion_condition_dim: int = 64
    euler_steps: int = 5
    n_samples: int = 5
    k_max: int = 10
    k_train: int = 8
    velocity_noise: float = 0.05
    flow_source: str = "noise"
    flow_source_noise: float = 0.1
    rollout_conditioning: str = "teacher"
    dynamics_runtime: str = "onnxruntime"

    # Halting (Section 4.3, Eq. variance)
    tau_u: float | None = None
    fixed_horizon: int | None = None
    predictor: str = "world_model"

    # Decoder and alignment (Appendix A Eqs. decoder, grid-reassembly; "Feature Alignment Layer")
    decoder_hidden: int = 512
    alignment_hidden: int = 256
    decoder_difference: bool = False
    decoder_warp_proposal: bool = False
    keep_hand_tokens_radius: int | None = None
    prediction_shrinkage: list[float] | None = None
    alignment_target: str = "current_state"
    world_model_action_loss_weight: float = 0.0
    still_hand_targets_cm: float | None = None

    # Training (Table "hyperparameters"; warmup/decay scaled by the configs for small runs)
    dropout: float = 0.0
    saliency_loss_weight: float = 0.1
    optimizer_lr: float = 3e-4
    optimizer_betas: tuple[float, float] = (0.9, 0.999)
    optimizer_weight_decay: float = 1e-2
    optimizer_grad_clip_norm: float = 1.0
    scheduler_warmup_steps: int = 2000
    scheduler_decay_steps: int = 200_000
    scheduler_decay_lr: float = 3e-6

    # Curriculum sampling weights (Appendix A "Training Protocol", Phase 2, Stage 3)
    sampling_weights_path: str | None = None
    sampling_weights_normalize_length: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        choices = {
            "backbone_adapter": BACKBONE_ADAPTERS,
            "stage": STAGES,
            "alignment_target": ALIGNMENT_TARGETS,
            "predictor": PREDICTORS,
            "execution_mode": EXECUTION_MODES,
            "dynamics_runtime": DYNAMICS_RUNTIMES,
            "flow_source": FLOW_SOURCES,
            "rollout_conditioning": ROLLOUT_CONDITIONINGS,
        }
        for name, valid in choices.items():
            if getattr(self, name) not in valid:
                raise ValueError(f"--policy.{name}={getattr(self, name)!r} is not known; valid: {', '.join(valid)}")
        not_identity = {k: v for k, v in self.normalization_mapping.items() if v != NormalizationMode.IDENTITY}
        if not_identity:
            raise ValueError(
                f"--policy.normalization_mapping must be IDENTITY for every feature type, got {not_identity}: AHEAD "
                "normalizes state and action with the frozen VLA's statistics in its own processor steps "
                "(processor_ahead.py); a checkpoint saved before that split needs its config.json mapping set to "
                "IDENTITY and its processors rebuilt with make_ahead_pre_post_processors"
            )
        if self.execution_mode == "retarget":
            self.n_action_steps = 1
        elif self.execution_mode == "open_loop":
            self.n_action_steps = self.chunk_size
        for name in ("euler_steps", "n_samples", "k_max", "k_train", "max_selected_tokens", "rollout_stride"):
            if getattr(self, name) < 1:
                raise ValueError(f"--policy.{name}={getattr(self, name)} must be >= 1")
        if self.keep_hand_tokens_radius is not None and self.keep_hand_tokens_radius < 0:
            raise ValueError(
                f"--policy.keep_hand_tokens_radius={self.keep_hand_tokens_radius} must be >= 0 (or null: splice all)"
            )
        if self.prediction_shrinkage is not None:
            factors = list(self.prediction_shrinkage)
            if len(factors) != self.k_max or not all(0.0 <= a <= 1.0 for a in factors):
                raise ValueError(
                    f"--policy.prediction_shrinkage={factors} must be k_max={self.k_max} factors in [0, 1] (one per "
                    "rollout step; lerobot-ahead-calibrate --what=prediction_shrinkage fits them), or null for none"
                )
            if self.fixed_horizon is not None and self.fixed_horizon > self.k_max:
                raise ValueError(
                    f"--policy.fixed_horizon={self.fixed_horizon} is beyond the {self.k_max} steps "
                    "--policy.prediction_shrinkage has factors for: recalibrate with that k_max, or set it to null"
                )
        if not (self.world_model_action_loss_weight >= 0 and math.isfinite(self.world_model_action_loss_weight)):
            raise ValueError(
                f"--policy.world_model_action_loss_weight={self.world_model_action_loss_weight} must be a finite "
                "number >= 0 (0: the paper's pretraining loss)"
            )
        if self.still_hand_targets_cm is not None and not (
            self.still_hand_targets_cm >= 0 and math.isfinite(self.still_hand_targets_cm)
        ):
            raise ValueError(
                f"--policy.still_hand_targets_cm={self.still_hand_targets_cm} must be a finite distance >= 0 [cm] "
                "(or null: every future frame is a target)"
            )
        if self.flow_source_noise < 0:
            raise ValueError(f"--policy.flow_source_noise={self.flow_source_noise} must be >= 0")
        if self.fixed_horizon is not None and self.fixed_horizon < 1:
            raise ValueError(f"--policy.fixed_horizon={self.fixed_horizon} must be >= 1 (or null: adaptive halting)")
        if self.n_samples < 2:
            raise ValueError("--policy.n_samples must be >= 2: the halting uncertainty is a sample variance")
        if self.encoder_dim % self.encoder_heads:
            raise ValueError(
                f"--policy.encoder_dim={self.encoder_dim} must be divisible by "
                f"--policy.encoder_heads={self.encoder_heads}"
            )
        if self.sampling_weights_path is not None and not str(self.sampling_weights_path).strip():
            raise ValueError("--policy.sampling_weights_path is empty: give the weights table, or null for none")
        if not 1 <= self.n_action_steps <= self.chunk_size:
            raise ValueError(f"--policy.n_action_steps={self.n_action_steps} must be in [1, {self.chunk_size}]")

    def validate_features(self) -> None:
        if self.action_feature is None:
            raise ValueError("ahead needs an `action` feature (the frozen VLA's action space)")
        if self.robot_state_feature is None:
            raise ValueError("ahead needs `observation.state` (the frozen VLA decodes from proprioception too)")

    @property
    def dt(self) -> float:
        """Seconds per rollout step (the ``dt`` of Eq. kinematic-update): ``rollout_stride / fps``."""
        return self.rollout_stride / self.fps

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr,
            betas=self.optimizer_betas,
            weight_decay=self.optimizer_weight_decay,
            grad_clip_norm=self.optimizer_grad_clip_norm,
        )

    def get_scheduler_preset(self) -> CosineDecayWithWarmupSchedulerConfig:
        return CosineDecayWithWarmupSchedulerConfig(
            peak_lr=self.optimizer_lr,
            decay_lr=self.scheduler_decay_lr,
            num_warmup_steps=self.scheduler_warmup_steps,
            num_decay_steps=self.scheduler_decay_steps,
        )

    @property
    def observation_delta_indices(self) -> list[int]:
        """Frames t, t+s, ..., t+K_train*s (s = ``rollout_stride``, 1 in the paper). Motion at t (from frames
        t-2..t) is a precomputed dataset feature (``lerobot-ahead-enrich-motion``), so the past frames
        themselves are not requested; the future tokens are the targets (Eq. pretrain-loss)."""
        return [k * self.rollout_stride for k in range(self.k_train + 1)]

    @property
    def action_delta_indices(self) -> None:
        return None

    @property
    def reward_delta_indices(self) -> None:
        return None
