"""`minivla`: a small OpenVLA-shaped VLA trained with `lerobot-train` (see configuration_minivla).

Paper: Section 3 (the frozen VLA's vision encoder ``phi``, language encoder and action decoder
``pi``) and the OpenVLA-OFT parallel decoding the paper's latency table assumes. The three parts are
separate methods (:meth:`MiniVLA.encode_patches`, the frozen instruction encoder,
:meth:`MiniVLA.decode_actions`) so AHEAD can decode from predicted tokens; the policy's own forward
is exactly ``decode_actions(encode_patches(image), ...)``, which is what makes the splice identity
hold bit for bit.
"""

from collections import deque

import torch
import torch.nn.functional as F  # noqa: N812
from lerobot.policies.pretrained import PreTrainedPolicy
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import Tensor, nn

from lerobot_ahead.backbones.interface import InstructionEmbedding, PatchGrid, check_images
from lerobot_ahead.backbones.text_encoder import MINILM_DIM, FrozenSentenceEncoder
from lerobot_ahead.policies.minivla.configuration_minivla import MiniVLAConfig
from lerobot_ahead.policies.minivla.keypoint_targets import PinholeGrid, soft_patch_targets
from lerobot_ahead.policies.minivla.transformer import Block

IMAGE_MEAN, IMAGE_STD = 0.5, 0.5
OBJECT_TOKEN_SCALE = 10.0  # the object token reads the head's meters as decimeters (offsets of ~0.1-3 dm)


def _block(config: MiniVLAConfig, cross: bool) -> Block:
    """One transformer block at the config's width, heads, feed-forward size and dropout rates."""
    return Block(
        config.dim_model, config.n_heads, config.dim_feedforward, config.dropout, cross, config.attention_dropout
    )


def _blocks(config: MiniVLAConfig, n: int, cross: bool) -> nn.ModuleList:
    return nn.ModuleList(_block(config, cross) for _ in range(n))


CONV_STEM_CHANNELS = (16, 32, 64, 128)
VOTE_CONTEXT_DIM = 16  # what the voting head's readout pools from the tokens besides the two points


class ChannelLayerNorm(nn.LayerNorm):
    """LayerNorm of a (B, C, H, W) map over C at each position (ConvNeXt's "channels_first" LayerNorm)."""

    def forward(self, x: Tensor) -> Tensor:
        return super().forward(x.permute(0, 2, 3, 1)).permute(0, 3, 1, 2)


def conv_stem(dim: int) -> nn.Sequential:
    """Pixels (B, 3, H, W) -> (B, dim, H/16, W/16): four 3x3 stride-2 convolutions, then a 1x1 projection.

    The convolutional stem of Xiao et al. 2021 ("Early Convolutions Help Transformers See Better") in place of
    ViT's 16x16 patch projection: still one token per 16x16 patch, but each token's features see where
    inside (and around) its patch the edges are, which a single linear projection trained from scratch
    learns slowly (``MiniVLAConfig.patch_stem``). Each convolution is normalized over its channels at every
    position (ConvNeXt's channels-first LayerNorm), not over the batch (BatchNorm would make a token depend
    on the other images, and break the splice identity) nor over the image (GroupNorm would let every pixel
    move every token): a token sees its patch and the 31-px window around it.
    """
    layers: list[nn.Module] = []
    in_channels = 3
    for channels in CONV_STEM_CHANNELS:
        layers += [nn.Conv2d(in_channels, channels, 3, stride=2, padding=1), ChannelLayerNorm(channels), nn.GELU()]
        in_channels = channels
    layers.append(nn.Conv2d(in_channels, dim, kernel_size=1))
    return nn.Sequential(*layers)


def sincos_grid(side: int, dim: int) -> Tensor:
    """Fixed 2-D sine-cosine position embedding ``(side, side, dim)``: half the channels the row, half the column."""
    quarter = dim // 4
    freqs = 1.0 / (100.0 ** (torch.arange(quarter, dtype=torch.float32) / max(quarter, 1)))
    pos = torch.arange(side, dtype=torch.float32)[:, None] * freqs[None]  # (side, quarter)
    axis = torch.cat([pos.sin(), pos.cos()], dim=-1)  # (side, dim/2)
    rows = axis[:, None, :].expand(side, side, -1)
    cols = axis[None, :, :].expand(side, side, -1)
    grid = torch.cat([rows, cols], dim=-1)
    return torch.nn.functional.pad(grid, (0, dim - grid.shape[-1]))


class ObjectAttentionHead(nn.Module):
    """The object's 3-vector read from the patch tokens by a learned query that attends over all of them
    (attention pooling, as a ViT's MAP head), then a linear readout in decimeters.

    Why not the spatial-softmax keypoints (``object_head_type="keypoints"``): a patch spans about 10 cm at the
    cup, and with the hand and the cup in neighbouring patches the two keypoints' score maps blur into each
    other; measured on a probe episode (docs/minivla.md, "Privileged ceiling"), keypoint 0 sat 0.4 patches off
    the cup towards the hand and keypoint 1 0.26 off the hand towards the cup, so a 9 cm offset read as 2 cm.
    A token's content says where inside its patch the cup's pixels are; attention over the tokens can read
    that sub-patch position, a softmax-weighted mean of patch centres cannot.
    """

    def __init__(self, config: MiniVLAConfig) -> None:
        super().__init__()
        d = config.dim_model
        self.query = nn.Parameter(torch.randn(1, 1, d) * 0.02)
        self.attend = _block(config, cross=True)
        self.norm = nn.LayerNorm(d)
        self.out = nn.Linear(d, 3)

    def forward(self, patch_tokens: Tensor) -> Tensor:
        """Patch tokens (B, N, d) -> (B, 3) in meters."""
        query = self.query.expand(patch_tokens.shape[0], -1, -1)
        return self.out(self.norm(self.attend(query, patch_tokens)))[:, 0] / OBJECT_TOKEN_SCALE


class ObjectVotingHead(nn.Module):
    """The object's and the TCP's image positions voted by the patch tokens, then the 3-vector from the two.

    Each token scores how much it sees of the object and of the TCP (one logit each, a softmax over the grid)
    and predicts both points' (row, col) relative to its own patch centre; a point's position is the
    score-weighted mean of the tokens' votes (CenterNet's heatmap plus sub-cell offset, read out as a
    soft-argmax, so it stays differentiable and predicted tokens move it). Why: a softmax-weighted mean of
    patch centres (the keypoints) is pulled towards the neighbouring patches it spreads over, 0.22-0.27
    patches (2-2.4 cm) at best in training and 0.3-0.4 towards each other with hand and cup side by side
    (docs/minivla.md), while the decoder needs the cup placed relative to the hand to well under 1 cm
    (``benchmarks/privileged_ceiling.py``). A vote from the token that holds the cup says where inside the
    patch it is. An MLP maps the two voted positions (and their difference) to the 3-vector (the cup-to-TCP
    offset in meters with ``object_position_relative``): the camera geometry, learned.
    """

    def __init__(self, config: MiniVLAConfig, side: int, state_dim: int = 0) -> None:
        super().__init__()
        d = config.dim_model
        rows, cols = torch.meshgrid(torch.arange(side), torch.arange(side), indexing="ij")
        self.register_buffer("centres", torch.stack([rows, cols], dim=-1).flatten(0, 1).float(), persistent=False)
        self.half_side = (side - 1) / 2
        self.norm = nn.LayerNorm(d)
        self.score = nn.Linear(d, 2)  # object, TCP
        self.vote = nn.Linear(d, 4)  # (row, col) of each, relative to the token's patch centre, in patches
        # config.vote_readout_reads_state: the readout also sees the (normalized) proprioception and a context
        # vector pooled from the tokens by a learned query (e.g. how high the support is), which fix where along
        # the camera ray the offset lies.
        self.reads_state = config.vote_readout_reads_state
        extra = 0
        if self.reads_state:
            self.context_query = nn.Parameter(torch.randn(1, 1, d) * 0.02)
            self.context = nn.MultiheadAttention(d, config.n_heads, batch_first=True)
            self.context_out = nn.Linear(d, VOTE_CONTEXT_DIM)
            extra = state_dim + VOTE_CONTEXT_DIM
        self.geometric = config.vote_readout == "camera"
        if self.geometric:
            # config.vote_readout="camera": no readout MLP. The tokens also vote for the object's world height (in
            # decimeters, weighted by the object scores), and the TCP's raw position comes from the state through
            # its dataset statistics, kept as buffers so a loaded checkpoint has them without the dataset.
            self.camera = PinholeGrid(
                config.keypoint_camera_position,
                config.keypoint_camera_target,
                config.keypoint_camera_fovy_deg,
                config.image_size,
                config.patch_size,
            )
            self.height = nn.Linear(d, 1)
            self.height_reader = config.camera_height
            if self.height_reader == "attention":  # a learned query over all tokens (e.g. the belt's edges)
                self.height_query = nn.Parameter(torch.randn(1, 1, d) * 0.02)
                self.height_attend = _block(config, cross=True)
            self.register_buffer("tcp_mean", torch.zeros(3))
            self.register_buffer("tcp_std", torch.ones(3))
        else:
            self.readout = nn.Sequential(
                nn.Linear(6 + extra, d), nn.GELU(), nn.Linear(d, d), nn.GELU(), nn.Linear(d, 3)
            )

    def logits(self, patch_tokens: Tensor) -> Tensor:
        """Scores (B, N, 2) of the object and the TCP over the patch tokens, before the softmax over N."""
        return self.score(self.norm(patch_tokens))

    def points(self, patch_tokens: Tensor) -> Tensor:
        """Voted (row, col) of the object and the TCP (B, 2, 2), in patches (patch centres integral)."""
        features = self.norm(patch_tokens)
        weights = self.score(features).softmax(dim=1)  # (B, N, 2)
        votes = self.centres[None, :, None, :] + self.vote(features).unflatten(-1, (2, 2))  # (B, N, 2, 2)
        return torch.einsum("bnk,bnkc->bkc", weights, votes)

    def forward(self, patch_tokens: Tensor, state: Tensor | None = None) -> Tensor:
        """Patch tokens (B, N, d) (and, with ``reads_state``, the decoder's normalized state (B, S); with the
        camera readout the whole normalized ``observation.state``, TCP x, y, z first) -> (B, 3) in meters."""
        if self.geometric:
            if state is None:
                raise ValueError("the camera readout needs the TCP's position: pass the normalized observation.state")
            return self.back_project(patch_tokens, state)
        points = (self.points(patch_tokens) - self.half_side) / self.half_side  # about [-1, 1]
        parts = [points.flatten(1), points[:, 0] - points[:, 1]]
        if self.reads_state:
            if state is None:
                raise ValueError("this voting head reads the state (vote_readout_reads_state): pass it")
            features = self.norm(patch_tokens)
            pooled, _ = self.context(self.context_query.expand(len(features), -1, -1), features, features)
            parts += [state, self.context_out(pooled[:, 0])]
        return self.readout(torch.cat(parts, dim=-1)) / OBJECT_TOKEN_SCALE

    def object_height(self, patch_tokens: Tensor) -> Tensor:
        """The object's world height (B,) in meters: voted by the tokens, weighted by their object scores
        (``camera_height="votes"``), or read by a learned query attending over all of them ("attention")."""
        features = self.norm(patch_tokens)
        if self.height_reader == "attention":
            query = self.height_query.expand(len(features), -1, -1)
            return self.height(self.height_attend(query, features))[:, 0, 0] / OBJECT_TOKEN_SCALE
        weights = self.score(features)[..., 0].softmax(dim=1)  # (B, N)
        return (weights * self.height(features)[..., 0]).sum(1) / OBJECT_TOKEN_SCALE

    def back_project(self, patch_tokens: Tensor, state: Tensor) -> Tensor:
        """The camera readout: the object-to-TCP offset (B, 3) in meters from the voted points and the state.

        ``seen = object - tcp_voted + project(tcp)``: the object's point corrected by the image shift this
        episode's camera jitter puts on the TCP (both points move alike near each other); ``seen`` is then
        back-projected through the nominal camera onto the plane at the voted height.
        """
        tcp = state[..., :3] * self.tcp_std + self.tcp_mean
        points = self.points(patch_tokens)  # (B, 2, 2) patches
        seen = points[:, 0] - points[:, 1] + self.camera(tcp)
        return self.camera.back_project(seen, self.object_height(patch_tokens)) - tcp


class MiniVLA(nn.Module):
    """ViT-style patch encoder + parallel action decoder over [instruction, patches, state]."""

    def __init__(self, config: MiniVLAConfig, state_dim: int, action_dim: int) -> None:
        super().__init__()
        d, side = config.dim_model, config.image_size // config.patch_size
        self.grid = PatchGrid(side, side, config.patch_size, (config.image_size, config.image_size))
        self.patch_embed = (
            conv_stem(d) if config.patch_stem == "conv" else nn.Conv2d(3, d, config.patch_size, config.patch_size)
        )
        self.row_embed = nn.Parameter(torch.randn(side, 1, d) * 0.02)  # learnable 2-D position embedding
        self.col_embed = nn.Parameter(torch.randn(1, side, d) * 0.02)
        # plus a fixed 2-D sine-cosine embedding (config.position_embedding="sincos"): where a patch is becomes
        # a smooth function of its token from the first step, so the decoder learns "object at this patch ->
        # reach there" across positions instead of separately for each of the 196 (measured: with learned
        # embeddings alone, 1000 steps on the static data still reached for the mean position).
        fixed = sincos_grid(side, d) if config.position_embedding == "sincos" else torch.zeros(side, side, d)
        self.register_buffer("fixed_position", fixed, persistent=False)
        self.encoder = _blocks(config, config.n_encoder_layers, cross=False)
        self.encoder_norm = nn.LayerNorm(d)
        self.instruction_proj = nn.Linear(MINILM_DIM, d)
        state_dims = config.state_dims if config.state_dims is not None else list(range(state_dim))
        self.register_buffer("state_index", torch.tensor(state_dims, dtype=torch.long), persistent=False)
        self.state_proj = nn.Linear(len(state_dims), d)
        self.source_embed = nn.Embedding(3, d)  # 0 instruction, 1 patch, 2 state
        self.action_queries = nn.Parameter(torch.randn(1, config.chunk_size, d) * 0.02)
        self.decoder = _blocks(config, config.n_decoder_layers, cross=True)
        self.decoder_norm = nn.LayerNorm(d)
        self.action_head = nn.Linear(d, action_dim)
        # Spatial-softmax keypoints over the patch tokens (Levine et al. 2016, "Deep Spatial Autoencoders"): each
        # keypoint is a softmax over the N tokens of a learned score, and its value the expected (row, col) grid
        # coordinate. The decoder reads them as extra memory tokens and through a linear skip to the action, so
        # "where is the object" is a near-linear read-out of the tokens from the first steps (measured: without
        # it 400-1000 steps learned no correlation between the cup's and the reach position). Computed from the
        # patch tokens only, so predicted future tokens move the keypoints, and the arm with them.
        self.n_keypoints = config.n_keypoints
        if self.n_keypoints:
            rows, cols = torch.meshgrid(torch.arange(side), torch.arange(side), indexing="ij")
            coords = torch.stack([rows, cols], dim=-1).flatten(0, 1).float() / (side - 1) * 2 - 1  # (N, 2) in [-1, 1]
            self.register_buffer("grid_coords", coords, persistent=False)
            self.keypoint_norm = nn.LayerNorm(d)
            self.keypoint_score = nn.Linear(d, self.n_keypoints)
            self.keypoint_proj = nn.Linear(2, d)
            self.keypoint_embed = nn.Parameter(torch.randn(1, self.n_keypoints, d) * 0.02)
            self.keypoint_skip = nn.Linear(2 * self.n_keypoints, config.chunk_size * action_dim)
        # Training-only auxiliary head (config.object_position_key): the object's world position from the keypoints.
        # Dense supervision of "where is the object" in the tokens; measured without it: after 1200 steps the reach
        # ignored the cup's position along the belt (docs/minivla.md). At inference only with decode_from_object_head.
        self.object_head: nn.Module | None = None
        if config.object_position_key is not None and config.object_head_type == "attention":
            self.object_head = ObjectAttentionHead(config)
        elif config.object_position_key is not None and config.object_head_type == "votes":
            self.object_head = ObjectVotingHead(config, side, len(state_dims))
        elif config.object_position_key is not None and self.n_keypoints:
            self.object_head = nn.Sequential(nn.Linear(2 * self.n_keypoints, d), nn.GELU(), nn.Linear(d, 3))
        # config.decode_from_object_head: the head's object position (or offset from the TCP) also reaches the action
        # through a linear skip, so what the auxiliary loss teaches is in the action from the first steps.
        self.object_skip = None
        if config.decode_from_object_head:
            self.object_skip = nn.Linear(3, config.chunk_size * action_dim)
        # config.object_token: the head's 3-vector is also one memory token of the decoder (in decimeters), so the
        # decoder's attention, not only a linear skip, can use it (e.g. "descend once the cup is under the hand").
        self.object_token = None
        if config.object_token:
            self.object_token = nn.Linear(3, d)
        # Training-only projection for supervised keypoints (config.keypoint_camera_position); no parameters.
        self.keypoint_camera = None
        if config.keypoint_camera_position is not None:
            self.keypoint_camera = PinholeGrid(
                config.keypoint_camera_position,
                config.keypoint_camera_target,
                config.keypoint_camera_fovy_deg,
                config.image_size,
                config.patch_size,
            )
        self.chunk_size, self.action_dim = config.chunk_size, action_dim

    def preprocess_images(self, images: Tensor) -> Tensor:
        check_images(images, self.grid, "minivla")
        return (images - IMAGE_MEAN) / IMAGE_STD

    def encode_patches(self, pixels: Tensor) -> Tensor:
        """(B, 3, 224, 224) preprocessed -> patch tokens (B, 196, d), row-major."""
        return self.contextualize(self.embed_patches(pixels))

    def embed_patches(self, pixels: Tensor) -> Tensor:
        """(B, 3, 224, 224) preprocessed -> the stem's per-patch features (B, 196, d), row-major, before the
        position embeddings and the encoder: each sees only its patch and the pixels around it (``conv_stem``)."""
        return self.patch_embed(pixels).permute(0, 2, 3, 1).flatten(1, 2)  # (B, N, d)

    def contextualize(self, patch_features: Tensor) -> Tensor:
        """The stem's features (B, N, d) -> patch tokens: position embeddings, the encoder over all patches, norm."""
        side = self.grid.rows
        x = patch_features.unflatten(1, (side, side)) + self.row_embed + self.col_embed + self.fixed_position
        x = x.flatten(1, 2)  # (B, N, d)
        for block in self.encoder:
            x = block(x)
        return self.encoder_norm(x)

    def keypoint_logits(self, patch_tokens: Tensor) -> Tensor:
        """The keypoints' scores over the patch tokens (B, N, K), before the softmax over N."""
        return self.keypoint_score(self.keypoint_norm(patch_tokens))

    def keypoints(self, patch_tokens: Tensor) -> Tensor:
        """Spatial-softmax keypoints (B, K, 2): expected (row, col) in [-1, 1] under each learned score."""
        weights = self.keypoint_logits(patch_tokens).softmax(dim=1)  # (B, N, K)
        return torch.einsum("bnk,nc->bkc", weights, self.grid_coords)

    def locate_object(self, patch_tokens: Tensor, state: Tensor | None = None) -> Tensor:
        """The auxiliary head's object position (B, 3) in meters, read from the patch tokens (a voting head with
        ``vote_readout_reads_state`` also reads the normalized state (B, S), as the decoder does)."""
        if self.object_head is None:
            raise RuntimeError("this minivla has no object head (object_position_key=None or n_keypoints=0)")
        if isinstance(self.object_head, ObjectVotingHead):
            if self.object_head.geometric or state is None:
                return self.object_head(patch_tokens, state)
            return self.object_head(patch_tokens, self._decoder_state(state))
        if isinstance(self.object_head, ObjectAttentionHead):
            return self.object_head(patch_tokens)
        return self.object_head(self.keypoints(patch_tokens).flatten(1))

    def _decoder_state(self, state: Tensor) -> Tensor:
        """The normalized state dims the decoder (and a state-reading object head) sees: ``config.state_dims``."""
        return state.index_select(-1, self.state_index)

    def decode_actions(
        self, patch_tokens: Tensor, instruction: InstructionEmbedding, state: Tensor, located: Tensor | None = None
    ) -> Tensor:
        """Patch tokens (B, N, d), instruction, normalized state (B, S) -> normalized chunk (B, K, A).

        ``located`` (B, 3) replaces the object head's reading of ``patch_tokens`` as the decoder's object input
        (training only, ``config.object_teacher_prob``); at inference it is always read from the tokens.
        """
        batch = patch_tokens.shape[0]
        device = patch_tokens.device
        words = self.instruction_proj(instruction.tokens.to(device)) + self.source_embed.weight[0]
        patches = patch_tokens + self.source_embed.weight[1]
        proprio = (self.state_proj(self._decoder_state(state)) + self.source_embed.weight[2]).unsqueeze(1)
        parts = [words, patches, proprio]
        keypoints = None
        if self.n_keypoints:
            keypoints = self.keypoints(patch_tokens)  # (B, K, 2) expected (row, col)
            parts.insert(2, self.keypoint_proj(keypoints) + self.keypoint_embed)
        if located is None and (self.object_skip is not None or self.object_token is not None):
            located = self.locate_object(patch_tokens, state)
        if self.object_token is not None:
            parts.insert(-1, self.object_token(located * OBJECT_TOKEN_SCALE).unsqueeze(1))
        memory = torch.cat(parts, dim=1)  # (B, L + N (+ K) + 1, d)
        extra = memory.shape[1] - words.shape[1]
        keep = torch.cat(
            [instruction.mask.to(device), torch.ones(batch, extra, dtype=torch.bool, device=device)],
            dim=1,
        )
        out = self.action_queries.expand(batch, -1, -1)
        for block in self.decoder:
            out = block(out, memory, keep)
        actions = self.action_head(self.decoder_norm(out))  # (B, K, A)
        if keypoints is not None:
            actions = actions + self.keypoint_skip(keypoints.flatten(1)).view(batch, self.chunk_size, self.action_dim)
        if self.object_skip is not None:
            actions = actions + self.object_skip(located).view(batch, self.chunk_size, self.action_dim)
        return actions


class MiniVLAPolicy(PreTrainedPolicy):
    """LeRobot policy around :class:`MiniVLA`; the frozen instruction encoder is not in its state dict."""

    config_class = MiniVLAConfig
    name = "minivla"

    def __init__(self, config: MiniVLAConfig, dataset_stats: dict | None = None, **kwargs) -> None:
        super().__init__(config)
        config.validate_features()
        self.config = config
        self.image_key = next(iter(config.image_features))
        self.model = MiniVLA(config, config.robot_state_feature.shape[0], config.action_feature.shape[0])
        # The raw TCP position for the relative auxiliary target (training only; not saved: lerobot-train passes
        # the dataset statistics to every policy it builds, resumed or not).
        self._tcp_mean = self._tcp_std = None
        state_stats = (dataset_stats or {}).get(OBS_STATE)
        if (config.object_position_relative or config.keypoint_camera_position) and state_stats is not None:
            self._tcp_mean = torch.as_tensor(state_stats["mean"], dtype=torch.float32).flatten()[:3]
            self._tcp_std = torch.as_tensor(state_stats["std"], dtype=torch.float32).flatten()[:3]
        head = self.model.object_head
        if isinstance(head, ObjectVotingHead) and head.geometric and self._tcp_mean is not None:
            head.tcp_mean.copy_(self._tcp_mean)
            head.tcp_std.copy_(self._tcp_std)
            object_stats = (dataset_stats or {}).get(config.object_position_key)
            if object_stats is not None:  # start the height vote at the objects' mean height
                with torch.no_grad():
                    head.height.bias.fill_(
                        float(torch.as_tensor(object_stats["mean"]).flatten()[2]) * OBJECT_TOKEN_SCALE
                    )
        # Kept out of the module registry: never saved, never in the optimizer, moved by _apply below.
        object.__setattr__(self, "text_encoder", FrozenSentenceEncoder())
        self.reset()

    def _apply(self, fn, *args, **kwargs):
        super()._apply(fn, *args, **kwargs)
        self.text_encoder._apply(fn, *args, **kwargs)
        return self

    def get_optim_params(self) -> dict:
        return self.model.parameters()

    def reset(self) -> None:
        self._action_queue: deque[Tensor] = deque(maxlen=self.config.n_action_steps)

    def encode_instruction(self, instructions: list[str]) -> InstructionEmbedding:
        return self.text_encoder(instructions, device=self.config.device or "cpu")

    def _chunk(
        self, batch: dict[str, Tensor], patch_tokens: Tensor | None = None, located: Tensor | None = None
    ) -> Tensor:
        if patch_tokens is None:
            patch_tokens = self._patch_tokens(batch)
        tasks = batch["task"]
        instructions = [tasks] * patch_tokens.shape[0] if isinstance(tasks, str) else list(tasks)
        instruction = self.encode_instruction(instructions)
        return self.model.decode_actions(patch_tokens, instruction, batch[OBS_STATE], located)

    def _patch_tokens(self, batch: dict[str, Tensor]) -> Tensor:
        return self.model.encode_patches(self.model.preprocess_images(batch[self.image_key]))

    @torch.no_grad()
    def predict_action_chunk(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        self.eval()
        return self._chunk(batch)

    @torch.no_grad()
    def select_action(self, batch: dict[str, Tensor], **kwargs) -> Tensor:
        self.eval()
        if not self._action_queue:
            chunk = self._chunk(batch)[:, : self.config.n_action_steps]  # (B, n, A)
            self._action_queue.extend(chunk.transpose(0, 1))
        return self._action_queue.popleft()

    def _raw_tcp(self, normalized_state: Tensor) -> Tensor:
        """TCP x, y, z in meters from the mean-std normalized ``observation.state`` (B, S)."""
        if self._tcp_mean is None:
            raise ValueError(
                "minivla: --policy.object_position_relative and supervised keypoints need the dataset's "
                "observation.state statistics to recover the raw TCP position; build the policy with "
                "make_policy(cfg, ds_meta=...) as lerobot-train does, or set --policy.object_position_relative=false "
                "and --policy.keypoint_camera_position=null"
            )
        mean, std = self._tcp_mean.to(normalized_state), self._tcp_std.to(normalized_state)
        return normalized_state[..., :3] * std + mean

    def forward(self, batch: dict[str, Tensor]) -> tuple[Tensor, dict]:
        """Action-chunk L1 (masked at episode ends), plus the auxiliary object-position L1 when the batch has it."""
        patch_tokens = self._patch_tokens(batch)
        # Frames whose target is far from the hand (normalized relative x, y of the chunk's first step) weigh
        # more: they are the few where only the image says where to go (config.reach_loss_weight).
        reach_size = batch[ACTION][:, 0, :2].norm(dim=-1)  # (B,)
        reach = 1.0 + self.config.reach_loss_weight * reach_size
        key = self.config.object_position_key
        logs: dict = {}
        object_loss = located = target = tcp = None
        if self.model.object_head is not None and key is not None and key in batch:
            target = batch[key].to(patch_tokens.dtype)
            if target.ndim == 3:  # (B, T, 3) when observation delta indices are set: the current frame is the last
                target = target[:, -1]
            needs_tcp = self.config.object_position_relative or self.model.keypoint_camera is not None
            tcp = self._raw_tcp(batch[OBS_STATE]) if needs_tcp else None
            offset = target - tcp if self.config.object_position_relative else target
            head = self.model.locate_object(patch_tokens, batch[OBS_STATE])
            object_error = F.l1_loss(head, offset, reduction="none").mean(-1)  # (B,)
            object_weight = self.config.object_reach_loss_weight
            object_reach = reach if object_weight is None else 1.0 + object_weight * reach_size
            object_loss = 10.0 * (object_error * object_reach).sum() / object_reach.sum()  # decimeters, reach-weighted
            logs["object_l1_dm"] = object_loss.item()
            voting = self.model.object_head
            if isinstance(voting, ObjectVotingHead) and voting.geometric:
                # the back-projected point lies on the plane at the voted height, so the offset's z is that
                # height minus the TCP's: its error is the height's, without reading the height again
                height_error = (head[:, 2] - offset[:, 2]).abs()  # (B,) meters
                logs["height_l1_cm"] = 100.0 * height_error.mean().item()
                object_loss = object_loss + self.config.camera_height_loss_weight * 10.0 * height_error.mean()
            located = self._decoder_object_input(head, offset)
        predicted = self._chunk(batch, patch_tokens, located)  # (B, K, A)
        error = F.l1_loss(predicted, batch[ACTION], reduction="none")
        valid = ~batch[f"{ACTION}_is_pad"].unsqueeze(-1) if f"{ACTION}_is_pad" in batch else torch.ones_like(error)
        weight = valid.to(error.dtype).expand_as(error) * reach[:, None, None]
        action_loss = (error * weight).sum() / weight.sum().clamp(min=1e-6)
        logs["l1_loss"] = action_loss.item()
        if object_loss is None:
            return action_loss, logs
        loss = action_loss + self.config.object_position_loss_weight * object_loss
        if self.model.keypoint_camera is not None:
            keypoint_loss, vote_loss, keypoint_logs = self._keypoint_loss(patch_tokens, target, tcp)
            logs |= keypoint_logs
            loss = loss + self.config.keypoint_loss_weight * keypoint_loss + self.config.vote_loss_weight * vote_loss
        return loss, logs

    def _decoder_object_input(self, head: Tensor, offset: Tensor) -> Tensor | None:
        """What the decoder reads as the object's 3-vector in training (config.object_head_detach,
        object_teacher_prob, object_teacher_noise_m). None: the head's own output (as at inference)."""
        cfg = self.config
        if not (cfg.object_head_detach or cfg.object_teacher_prob > 0):
            return None
        located = head.detach() if cfg.object_head_detach else head
        if cfg.object_teacher_prob > 0:
            teacher = offset + cfg.object_teacher_noise_m * torch.randn_like(offset)
            use_teacher = torch.rand(offset.shape[0], 1, device=offset.device) < cfg.object_teacher_prob
            located = torch.where(use_teacher, teacher, located)
        return located

    def _keypoint_loss(self, patch_tokens: Tensor, object_position: Tensor, tcp: Tensor) -> tuple[Tensor, Tensor, dict]:
        """Cross-entropy of keypoints 0 (object) and 1 (TCP) against the patches they project to (config); with
        the voting head, of its two score maps, plus the L1 of its voted positions (``vote_loss_weight``) and of
        their difference (``vote_difference_loss_weight``)."""
        head = self.model.object_head
        voting = isinstance(head, ObjectVotingHead)
        logits = head.logits(patch_tokens) if voting else self.model.keypoint_logits(patch_tokens)[..., :2]
        log_p = logits.log_softmax(dim=1)  # (B, N, 2)
        side = self.model.grid.rows
        total, vote_total, logs = patch_tokens.new_zeros(()), patch_tokens.new_zeros(()), {}
        projections: list[tuple[Tensor, Tensor]] = []
        if voting:
            located = head.points(patch_tokens)  # (B, 2, 2) patch units
        else:
            grid_coords = (self.model.grid_coords + 1) / 2 * (side - 1)  # (N, 2) patch units
            located = torch.einsum("bnk,nc->bkc", log_p.exp(), grid_coords)
        for k, (name, points) in enumerate((("object", object_position), ("tcp", tcp))):
            centres = self.model.keypoint_camera(points)
            inside = ((centres > -0.5) & (centres < side - 0.5)).all(-1)
            count = inside.sum().clamp(min=1)
            target = soft_patch_targets(centres, side, self.config.keypoint_target_sigma)
            ce = -(target * log_p[..., k]).sum(-1)
            ce = (ce * inside).sum() / count
            miss = (located[:, k] - centres).norm(dim=-1)
            total = total + ce
            if voting:
                vote_l1 = ((located[:, k] - centres).abs().sum(-1) * inside).sum() / count
                vote_total = vote_total + vote_l1
                logs[f"vote_{name}_l1_patches"] = vote_l1.item()
            logs[f"kp_{name}_ce"] = ce.item()
            logs[f"kp_{name}_err_patches"] = ((miss * inside).sum() / count).item()
            projections.append((centres, inside))
        if voting and self.config.vote_difference_loss_weight > 0:
            (cup, cup_inside), (hand, hand_inside) = projections
            both = cup_inside & hand_inside
            difference = ((located[:, 0] - located[:, 1]) - (cup - hand)).abs().sum(-1)
            difference_l1 = (difference * both).sum() / both.sum().clamp(min=1)
            logs["vote_difference_l1_patches"] = difference_l1.item()
            vote_total = vote_total + self.config.vote_difference_loss_weight * difference_l1
        return total, vote_total, logs
