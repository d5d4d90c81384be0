"""Configuration of `minivla`, the embedded OpenVLA-shaped VLA (`--policy.type=minivla`).

Paper: Section 3 and Appendix A (AHEAD wraps a frozen OpenVLA: 224x224 input, 16x16 patches, N = 196
patch tokens; OpenVLA-OFT-style parallel decoding of an action chunk). `minivla` has that shape at
a size that trains on a 2-core CPU: a ViT-style patch encoder, the frozen MiniLM instruction encoder
(:mod:`lerobot_ahead.backbones.text_encoder`), and a parallel action decoder whose learned action
queries attend to [instruction tokens, patch tokens, proprioception]. The decoder sees the scene only
through the patch tokens, so predicted future tokens change where the arm goes.
"""

from dataclasses import dataclass, field

from lerobot.configs import NormalizationMode, PreTrainedConfig
from lerobot.optim.optimizers import AdamWConfig
from lerobot.optim.schedulers import CosineDecayWithWarmupSchedulerConfig

from lerobot_ahead.policies.processor_pipelines import check_gripper_levels


@PreTrainedConfig.register_subclass("minivla")
@dataclass
class MiniVLAConfig(PreTrainedConfig):
    """Attributes:
    image_size: square input side (OpenVLA: 224).
    patch_size: ViT patch side (OpenVLA: 16, giving 14x14 = 196 tokens).
    patch_stem: how pixels become the 196 patch tokens. "linear": one 16x16 stride-16 projection (the
        original ViT; the shipped checkpoint). "conv": four 3x3 stride-2 convolutions (channel LayerNorm, GELU) and
        a 1x1 projection, the same 14x14 grid (Xiao et al. 2021, "Early Convolutions Help Transformers See
        Better"; ViT's own hybrid variant). A static grasp needs the cup located to about 1 cm, 1.2 px at the
        camera (docs/minivla.md, "Privileged ceiling"); a linear patch projection trained from scratch on a
        few hundred episodes located it within 3 px.
    dim_model: token width d (OpenVLA's is 4096; 128 keeps CPU training within an hour).
    n_heads, dim_feedforward, n_encoder_layers, n_decoder_layers: transformer sizes.
    chunk_size: actions decoded in parallel per query (OpenVLA-OFT: K = 8).
    n_action_steps: actions executed per query (1 = closed loop, re-query every step:
        the paper's "Retargeting VLA"; chunk_size = open-loop chunk execution).
    dropout: in encoder and decoder during training (on each block's residual branches).
    attention_dropout: dropout on the attention probabilities during training; None: ``dropout``. On CPU it
        is a third of a training step: PyTorch draws a Bernoulli mask over every (B, heads, N, N) attention
        map, 5M draws per encoder layer at batch 32 (measured on this 2-core machine, batch 32: 1.02 s per
        step with it at 0.1, 0.66 s at 0; docs/minivla.md, "One hour from scratch, 3300 steps"). The one-hour recipe
        sets it to 0.
    object_position_key: a training-only target, the object's world position (written by
        ``lerobot-ahead-expose-privileged`` as ``observation.privileged.object_position``). When the
        training batch has it, an auxiliary head regresses it from the spatial-softmax keypoints of
        the patch tokens, so the encoder learns where the object is from dense supervision instead
        of only through the action loss. Never an input feature: dropped from ``input_features``,
        absent at inference. None: no auxiliary loss.
    object_position_loss_weight: weight of that loss (L1 in decimeters) next to the action L1.
    object_position_relative: regress the object's offset from the TCP (object - TCP x, y, z) instead of
        its world position. The offset is what a relative action needs, and it is nearly invariant to
        the per-episode camera jitter (Appendix B: +-1 cm, +-1 deg, about 2 cm at the table), which
        an absolute position read from one camera is not. Needs the dataset's ``observation.state``
        statistics (``lerobot-train`` passes them) to recover the raw TCP from the normalized state.
    use_relative_actions: train on and predict actions relative to the current state (action - state
        for every dimension but those named in ``relative_exclude_joints``), with LeRobot's own
        ``RelativeActionsProcessorStep`` / ``AbsoluteActionsProcessorStep`` pair as pi0.5 does (OpenPI's
        delta actions; OpenVLA-OFT predicts deltas too). The dataset's ``action`` statistics must then be
        relative ones: ``lerobot-edit-dataset --operation.type=recompute_stats
        --operation.relative_action=true --operation.chunk_size=<chunk_size>``. The first action
        dimensions pair with the first state dimensions (target x, y, z, yaw with TCP x, y, z, yaw).
    relative_exclude_joints: action names kept absolute (the gripper command is not a state offset).
    keypoint_camera_position, keypoint_camera_target, keypoint_camera_fovy_deg: a look-at pinhole
        camera (world frame, as the sim's ``CameraPose``) for *supervised keypoints*, training only:
        keypoint 0's score map over the patch tokens is trained (cross-entropy) towards the patch the
        object projects to (``object_position_key``), keypoint 1's towards the TCP's (raw
        ``observation.state`` x, y, z). A per-patch target teaches the encoder where the cup and the hand
        are far faster than regressing a world position through the keypoints (measured, docs/minivla.md);
        the decoder then reads both image positions. The per-episode camera jitter (about 5 px) is
        inside the target's spread. None: no keypoint supervision.
    keypoint_target_sigma: spread of the soft target, in patches.
    keypoint_loss_weight: weight of the two cross-entropies next to the action L1.
    decode_from_object_head: the auxiliary head's output (the object's position, or its offset from the
        TCP) is also added to the action through a linear skip, so the decoder gets the localization the
        head is trained for as one 3-vector (measured: with the head only shaping the encoder, after 800
        steps its offset was 1.2 cm off while the action at the episode start still missed the cup by
        12 cm, docs/minivla.md). Still read from the patch tokens only (tokens -> keypoints -> head), so
        predicted tokens move it. Needs ``object_position_key``.
    reach_loss_weight: weight each sample's action L1 by ``1 + c * |a_xy|`` with ``a_xy`` its first target
        x, y as normalized (with relative actions: how far the target is from the hand, in standard
        deviations). The frames that need a long reach (the arm at home, the cup somewhere on the table)
        are few (about 7%) and the only ones where the image alone says where to go; an L1 loss gives
        every frame the same gradient, so without it the decoder learned them last (measured:
        docs/minivla.md). The object head's L1 is weighted the same way (measured: unweighted, after 400
        steps it located the cup 12 cm off at the episode start while its keypoints were within half a
        patch). 0: plain L1.
    object_head_type: "keypoints": the head is an MLP on the spatial-softmax keypoints (shipped checkpoint);
        "attention": a learned query attends over the patch tokens (``ObjectAttentionHead``), which reads
        where inside a patch the object is (keypoints blur neighbouring patches: docs/minivla.md);
        "votes": every patch token scores how much of the object and of the TCP it sees and votes for their
        image positions relative to its own patch centre (``ObjectVotingHead``: CenterNet's heatmap and
        offset read out as a soft-argmax), and an MLP turns the two voted positions into the 3-vector. The
        votes are trained on the camera projections, so it needs ``keypoint_camera_position``.
    vote_loss_weight: weight of the voted positions' L1 (in patches) against the projections ("votes" head).
    vote_readout_reads_state: the "votes" head's MLP also reads the normalized ``observation.state`` (the
        decoder's ``state_dims``) and a context vector attention-pooled from the patch tokens. Two image points
        fix a 3-D offset only up to the camera ray: with the hand above the cup on the line of sight the two
        points coincide although the hand is 5 cm short and 8 cm high (traced, docs/minivla.md, "A convolutional
        stem"); the hand's height from proprioception and the support's height from the image (the belt's side
        face) were to resolve it. Measured: it fixed the height, not the depth, and grasped 4% of static
        conveyor episodes against 20% without it, so the recipes leave it off.
    vote_readout: how the "votes" head turns its two voted image points into the object-to-TCP offset.
        "mlp": a learned MLP on the two points and their difference (it cannot tell depth along the camera
        ray: the hand on the cup's line of sight reads as "at the cup", traced in docs/minivla.md). "camera":
        geometry instead of a guess. The TCP's world position is known from ``observation.state``; its voted
        image point against its projection through the nominal camera (``keypoint_camera_*``) measures this
        episode's camera jitter where the hand is; the object's voted point, shifted by the same amount, is
        back-projected onto the horizontal plane at the object's height (voted by the same tokens, from their
        appearance); the offset is that world point minus the TCP. No depth ambiguity, and it holds for states
        no demonstration visited. Needs ``object_position_relative`` (the head's target is the offset).
        Measured (docs/minivla.md, "A camera readout"): 32% of static conveyor episodes against 10% for the
        MLP readout on the same data; the shipped four-scene checkpoint uses it.
    vote_difference_loss_weight: weight of an L1 (in patches) of the voted cup-minus-TCP image vector against
        the projections' difference. The per-point targets come from the nominal camera, off the rendered image
        by this episode's camera jitter (up to ~3 px at the cup); the jitter moves both points alike, so their
        difference, which is what the camera readout uses, has a clean target. Scaled by ``vote_loss_weight``
        like the per-point L1; 0: only the per-point L1.
    camera_height: where the camera readout gets the object's height. "votes": each token also votes for it,
        weighted by its object score (the cup's own tokens). "attention": a learned query attends over all the
        tokens, so the support's edges far from the cup can say how high it is (traced: the cup's own tokens
        voted 2-3 cm low on high belts, and with the hand over the cup 3 cm high, docs/minivla.md).
    camera_height_loss_weight: weight of an extra L1 (in decimeters) of that height against the object's
        recorded height; the offset's own L1 already trains it through its z component (0: only that).
    gripper_levels: the postprocessor snaps the executed gripper command to the nearest of these (the
        demonstrations' commands, e.g. [0, 0.2, 1] for the pick expert's open / pre-close / closed), as
        OpenVLA-OFT binarizes its gripper; None: the regressed value as it is. Inference only: training and
        the loss are unchanged, so it can be set on a trained checkpoint (``benchmarks/policy_success.py
        --gripper-levels``). Measured on the static conveyor: 32% with and without it (docs/minivla.md), so the
        recipes leave it unset.
    object_reach_loss_weight: the object head's own reach weight (None: ``reach_loss_weight``). Episode starts,
        where only the image says where the cup is, are ~3% of the frames; the head fitted on them (2 in 3
        frames) located the cup at starts within 3.2 / 3.6 cm where the jointly trained one was 3.4 / 8.8 off
        (docs/minivla.md, "Jittered starts").
    object_token: the object head's 3-vector (the object's position or its offset from the TCP, read from the
        patch tokens' keypoints) is also one memory token of the action decoder, so its attention can use it,
        not only the linear skip of ``decode_from_object_head``. Needs the object head.
    object_head_detach: the action loss does not reach the object head through the decoder's object input:
        the head is trained by its own L1 only (measured, docs/minivla.md "Privileged ceiling": a decoder
        trained jointly with the head learned the head's shrunk offsets, and a better head alone did not help).
    object_teacher_prob, object_teacher_noise_m: in training, each sample's object input to the decoder is,
        with this probability, the recorded offset (``object_position_key``) plus Gaussian noise of this std
        (meters) instead of the head's reading; the decoder learns the action as a function of an accurate
        object input and of the head's real errors. Inference always reads the head (from the tokens). 0:
        always the head.
    optimizer_*, scheduler_*: AdamW with warmup and cosine decay.
    """

    # Input / output structure
    n_obs_steps: int = 1
    chunk_size: int = 8
    n_action_steps: int = 1
    normalization_mapping: dict[str, NormalizationMode] = field(
        default_factory=lambda: {
            "VISUAL": NormalizationMode.IDENTITY,  # images are normalized inside the model, as OpenVLA's processor does
            "STATE": NormalizationMode.MEAN_STD,
            "ACTION": NormalizationMode.MEAN_STD,
        }
    )

    # Architecture
    image_size: int = 224
    patch_size: int = 16
    dim_model: int = 128
    patch_stem: str = "linear"
    position_embedding: str = "sincos"  # "sincos": learned + fixed 2-D sine-cosine; "learned": learned only
    # Which observation.state dims the decoder reads (None: all). The static-scene config keeps z, yaw and the
    # gripper opening and drops the TCP x, y and the joints: with them the decoder learns to continue the arm's
    # current motion from proprioception (the copycat shortcut: measured, 1000 steps with the full state still
    # ignored where the cup was), and where the object is must come from the patch tokens (issue "frozen VLA").
    state_dims: list[int] | None = None
    n_keypoints: int = 8  # spatial-softmax keypoints read from the patch tokens by the decoder (0: none)
    n_heads: int = 4
    dim_feedforward: int = 384
    n_encoder_layers: int = 4
    n_decoder_layers: int = 2
    dropout: float = 0.1
    attention_dropout: float | None = None
    object_position_key: str | None = "observation.privileged.object_position"
    object_position_loss_weight: float = 1.0
    object_position_relative: bool = False
    use_relative_actions: bool = False
    relative_exclude_joints: list[str] = field(default_factory=lambda: ["gripper"])
    action_feature_names: list[str] | None = None  # set by LeRobot's make_policy from the dataset
    keypoint_camera_position: list[float] | None = None
    keypoint_camera_target: list[float] | None = None
    keypoint_camera_fovy_deg: float = 60.0
    keypoint_target_sigma: float = 0.5
    keypoint_loss_weight: float = 0.2
    decode_from_object_head: bool = False
    reach_loss_weight: float = 0.0
    object_reach_loss_weight: float | None = None
    object_head_type: str = "keypoints"
    vote_loss_weight: float = 1.0
    vote_readout_reads_state: bool = False
    vote_readout: str = "mlp"
    vote_difference_loss_weight: float = 0.0
    camera_height: str = "votes"
    camera_height_loss_weight: float = 0.0
    gripper_levels: list[float] | None = None
    object_token: bool = False
    object_head_detach: bool = False
    object_teacher_prob: float = 0.0
    object_teacher_noise_m: float = 0.0

    # Training preset
    optimizer_lr: float = 3e-4
    optimizer_weight_decay: float = 1e-4
    optimizer_grad_clip_norm: float = 1.0
    scheduler_warmup_steps: int = 500
    scheduler_decay_steps: int = 20_000
    scheduler_decay_lr: float = 1e-5

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.image_size % self.patch_size:
            raise ValueError(
                f"--policy.image_size={self.image_size} must be a multiple of --policy.patch_size={self.patch_size}"
            )
        if self.dim_model % self.n_heads:
            raise ValueError(
                f"--policy.dim_model={self.dim_model} must be divisible by --policy.n_heads={self.n_heads}"
            )
        if not 1 <= self.n_action_steps <= self.chunk_size:
            raise ValueError(
                f"--policy.n_action_steps={self.n_action_steps} must be in [1, chunk_size={self.chunk_size}]"
            )
        if self.patch_stem not in ("linear", "conv"):
            raise ValueError(f"--policy.patch_stem={self.patch_stem!r}: use 'linear' or 'conv'")
        if self.patch_stem == "conv" and self.patch_size != 16:
            raise ValueError(
                f"--policy.patch_stem=conv downsamples by 16 (four stride-2 convolutions); "
                f"--policy.patch_size={self.patch_size} needs --policy.patch_stem=linear"
            )
        for name in ("dropout", "attention_dropout"):
            value = getattr(self, name)
            if value is not None and not 0.0 <= value < 1.0:
                raise ValueError(f"--policy.{name}={value} must be in [0, 1)")
        if self.position_embedding not in ("sincos", "learned"):
            raise ValueError(f"--policy.position_embedding={self.position_embedding!r}: use 'sincos' or 'learned'")
        if self.state_dims is not None and (not self.state_dims or min(self.state_dims) < 0):
            raise ValueError(f"--policy.state_dims={self.state_dims} must list non-negative observation.state indices")
        if self.n_obs_steps != 1:
            raise ValueError(f"--policy.n_obs_steps={self.n_obs_steps}: minivla reads one frame (use 1)")
        if self.object_position_key is not None and self.object_position_key.split(".")[0] != "observation":
            raise ValueError(
                f"--policy.object_position_key={self.object_position_key!r}: LeRobot passes only observation.* keys to "
                "forward; expose it with lerobot-ahead-expose-privileged (observation.privileged.object_position)"
            )
        if (self.keypoint_camera_position is None) != (self.keypoint_camera_target is None) or any(
            v is not None and len(v) != 3 for v in (self.keypoint_camera_position, self.keypoint_camera_target)
        ):
            raise ValueError(
                "--policy.keypoint_camera_position and --policy.keypoint_camera_target go together, 3 numbers each "
                "(world x, y, z of the camera and of the point it looks at)"
            )
        votes = self.object_head_type == "votes"
        if votes and (self.keypoint_camera_position is None or self.object_position_key is None):
            raise ValueError(
                "--policy.object_head_type=votes trains its votes on the camera projections of the object and the "
                "TCP: set --policy.keypoint_camera_position (and _target, _fovy_deg) and --policy.object_position_key"
            )
        if self.vote_readout_reads_state and not votes:
            raise ValueError(
                "--policy.vote_readout_reads_state=true is an option of the voting head: set "
                "--policy.object_head_type=votes (or leave it false)"
            )
        if self.vote_readout not in ("mlp", "camera"):
            raise ValueError(f"--policy.vote_readout={self.vote_readout!r}: use 'mlp' or 'camera'")
        if self.vote_readout == "camera" and not (
            votes and self.object_position_relative and not self.vote_readout_reads_state
        ):
            raise ValueError(
                "--policy.vote_readout=camera back-projects the voting head's points into the object-to-TCP "
                "offset: it needs --policy.object_head_type=votes, --policy.object_position_relative=true and "
                "--policy.vote_readout_reads_state=false"
            )
        if self.camera_height not in ("votes", "attention") or self.camera_height_loss_weight < 0:
            raise ValueError(
                f"--policy.camera_height={self.camera_height!r} must be 'votes' or 'attention' and "
                f"--policy.camera_height_loss_weight={self.camera_height_loss_weight} >= 0"
            )
        if self.gripper_levels is not None:
            check_gripper_levels(self.gripper_levels, "--policy.gripper_levels")
        if self.vote_difference_loss_weight < 0 or (self.vote_difference_loss_weight > 0 and not votes):
            raise ValueError(
                f"--policy.vote_difference_loss_weight={self.vote_difference_loss_weight}: must be >= 0, and > 0 "
                "only with --policy.object_head_type=votes"
            )
        if self.vote_loss_weight < 0:
            raise ValueError(f"--policy.vote_loss_weight={self.vote_loss_weight} must be >= 0")
        if (
            self.keypoint_camera_position is not None
            and not votes
            and (self.n_keypoints < 2 or self.object_position_key is None)
        ):
            raise ValueError(
                "supervised keypoints (--policy.keypoint_camera_position) need --policy.n_keypoints >= 2 and "
                "--policy.object_position_key (keypoint 0 follows the object, keypoint 1 the TCP)"
            )
        has_object_head = self.object_position_key is not None and (
            self.n_keypoints > 0 or self.object_head_type in ("attention", "votes")
        )
        if self.decode_from_object_head and not has_object_head:
            raise ValueError(
                "--policy.decode_from_object_head=true needs the object head: set --policy.object_position_key "
                "and --policy.n_keypoints > 0 (or --policy.object_head_type=attention or votes)"
            )
        if self.object_head_type not in ("keypoints", "attention", "votes"):
            raise ValueError(
                f"--policy.object_head_type={self.object_head_type!r}: use 'keypoints', 'attention' or 'votes'"
            )
        decoder_reads_head = self.decode_from_object_head or self.object_token
        if self.object_token and not has_object_head:
            raise ValueError(
                "--policy.object_token=true needs the object head: set --policy.object_position_key and "
                "--policy.n_keypoints > 0 (or --policy.object_head_type=attention or votes)"
            )
        if not 0.0 <= self.object_teacher_prob <= 1.0 or self.object_teacher_noise_m < 0:
            raise ValueError(
                f"--policy.object_teacher_prob={self.object_teacher_prob} must be in [0, 1] and "
                f"--policy.object_teacher_noise_m={self.object_teacher_noise_m} >= 0"
            )
        if (self.object_teacher_prob > 0 or self.object_head_detach) and not decoder_reads_head:
            raise ValueError(
                "--policy.object_teacher_prob / --policy.object_head_detach act on the decoder's object input: "
                "set --policy.object_token=true or --policy.decode_from_object_head=true"
            )
        if self.reach_loss_weight < 0:
            raise ValueError(f"--policy.reach_loss_weight={self.reach_loss_weight} must be >= 0 (0: plain L1)")
        if self.object_reach_loss_weight is not None and self.object_reach_loss_weight < 0:
            raise ValueError(f"--policy.object_reach_loss_weight={self.object_reach_loss_weight} must be >= 0")
        if self.object_position_loss_weight < 0:
            raise ValueError(f"--policy.object_position_loss_weight={self.object_position_loss_weight} must be >= 0")

    def validate_features(self) -> None:
        if self.object_position_key is not None:
            self.input_features.pop(self.object_position_key, None)  # a training target, never a model input
        if len(self.image_features) != 1:
            raise ValueError(
                f"minivla reads exactly one camera (the fixed third-person view); got image features "
                f"{list(self.image_features)}. Drop or rename the others with --rename_map."
            )
        (image,) = self.image_features.values()
        if tuple(image.shape[-2:]) != (self.image_size, self.image_size):
            raise ValueError(
                f"minivla expects {self.image_size}x{self.image_size} images; the dataset/env provides "
                f"{tuple(image.shape)}. Record at 224x224 (--env.image_size=224) or set --policy.image_size."
            )
        if self.action_feature is None:
            raise ValueError("minivla needs an `action` feature in the dataset")

    @property
    def num_patches(self) -> int:
        return (self.image_size // self.patch_size) ** 2

    def get_optimizer_preset(self) -> AdamWConfig:
        return AdamWConfig(
            lr=self.optimizer_lr, weight_decay=self.optimizer_weight_decay, grad_clip_norm=self.optimizer_grad_clip_norm
        )

    def get_scheduler_preset(self) -> CosineDecayWithWarmupSchedulerConfig:
        return CosineDecayWithWarmupSchedulerConfig(
            peak_lr=self.optimizer_lr,
            decay_lr=self.scheduler_decay_lr,
            num_warmup_steps=self.scheduler_warmup_steps,
            num_decay_steps=self.scheduler_decay_steps,
        )

    @property
    def observation_delta_indices(self) -> None:
        return None

    @property
    def action_delta_indices(self) -> list[int]:
        return list(range(self.chunk_size))

    @property
    def reward_delta_indices(self) -> None:
        return None
