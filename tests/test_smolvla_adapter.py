"""LeRobot's SmolVLA behind the frozen-backbone interface (paper Section 3), on a tiny local SmolVLA.

No Hub: the SmolVLM config (SigLIP-style vision tower, Llama text model, pixel-shuffle connector), a
WordLevel tokenizer and the SmolVLM processor are written to a local folder that SmolVLA's
``vlm_model_name`` points at, with ``load_vlm_weights=False`` (random weights). The SmolVLA checkpoint
itself is a local ``save_pretrained`` folder loaded through ``SmolVLAPolicy.from_pretrained``.
"""

from pathlib import Path

import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.policies.act.configuration_act import ACTConfig
from lerobot.policies.smolvla.configuration_smolvla import SmolVLAConfig
from lerobot.policies.smolvla.modeling_smolvla import SmolVLAPolicy
from lerobot.policies.smolvla.processor_smolvla import make_smolvla_pre_post_processors
from lerobot.utils.constants import ACTION, OBS_STATE
from torch import nn

from lerobot_ahead.backbones import BackboneError, BackboneReference, PatchGrid
from lerobot_ahead.backbones.smolvla_adapter import SmolVLABackbone, patch_grid_for

FRONT, WRIST = "observation.images.front", "observation.images.wrist"
TASKS = ["pick up the red cup from the conveyor belt", "place it in the blue bowl"]
STATE_DIM, ACTION_DIM = 6, 5
SPECIAL = ["<pad>", "<unk>", "<fake_token_around_image>", "<global-img>", "<image>", "<end_of_utterance>"]


def write_tiny_vlm(folder: Path) -> Path:
    """A SmolVLM config + tokenizer + processor small enough for CPU tests (64x64 encoder, 4x4 tokens of 64-d)."""
    from tokenizers import Tokenizer, models, pre_tokenizers
    from transformers import (
        PreTrainedTokenizerFast,
        SmolVLMConfig,
        SmolVLMImageProcessor,
        SmolVLMProcessor,
        SmolVLMVideoProcessor,
    )

    words = sorted({w for task in TASKS for w in task.split()})
    vocab = {token: i for i, token in enumerate([*SPECIAL, "\n", *words])}
    backend = Tokenizer(models.WordLevel(vocab=vocab, unk_token="<unk>"))
    backend.pre_tokenizer = pre_tokenizers.Sequence(  # words, and the newline SmolVLA appends as its own token
        [pre_tokenizers.Split(" ", behavior="removed"), pre_tokenizers.Split("\n", behavior="isolated")]
    )
    named = ("fake_image_token", "global_image_token", "image_token", "end_of_utterance_token")
    tokenizer = PreTrainedTokenizerFast(
        tokenizer_object=backend,
        pad_token="<pad>",
        unk_token="<unk>",
        extra_special_tokens=dict(zip(named, SPECIAL[2:], strict=True)),
    )
    config = SmolVLMConfig(
        vision_config={
            "hidden_size": 32,
            "intermediate_size": 64,
            "num_hidden_layers": 1,
            "num_attention_heads": 2,
            "image_size": 64,
            "patch_size": 8,
        },
        text_config={
            "model_type": "llama",
            "hidden_size": 64,
            "intermediate_size": 128,
            "num_hidden_layers": 2,  # layer 0 self-attention, layer 1 cross-attention (self_attn_every_n_layers=2)
            "num_attention_heads": 4,
            "num_key_value_heads": 2,
            "head_dim": 16,
            "vocab_size": len(vocab),
            "max_position_embeddings": 256,
        },
        scale_factor=2,
        image_token_id=vocab["<image>"],
        pad_token_id=vocab["<pad>"],
    )
    config.save_pretrained(folder)
    image_processor = SmolVLMImageProcessor(size={"longest_edge": 64}, max_image_size={"longest_edge": 64})
    processor = SmolVLMProcessor(image_processor, tokenizer, SmolVLMVideoProcessor(), image_seq_len=16)
    processor.save_pretrained(folder)
    return folder


def tiny_config(vlm: Path, cameras: tuple[str, ...] = (FRONT,), **overrides) -> SmolVLAConfig:
    features = {key: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 224, 224)) for key in cameras}
    features[OBS_STATE] = PolicyFeature(type=FeatureType.STATE, shape=(STATE_DIM,))
    return SmolVLAConfig(
        vlm_model_name=str(vlm),
        load_vlm_weights=False,
        resize_imgs_with_padding=(64, 64),
        chunk_size=8,
        n_action_steps=8,
        max_state_dim=16,
        max_action_dim=8,
        num_steps=3,
        device="cpu",
        push_to_hub=False,
        input_features=features,
        output_features={ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(ACTION_DIM,))},
        **overrides,
    )


STATS = {
    OBS_STATE: {"mean": torch.linspace(-1, 1, STATE_DIM), "std": torch.linspace(0.5, 2, STATE_DIM)},
    ACTION: {"mean": torch.zeros(ACTION_DIM), "std": torch.ones(ACTION_DIM)},
}


def observation(seed: int, camera: str = FRONT) -> dict:
    g = torch.Generator().manual_seed(seed)
    return {camera: torch.rand(2, 3, 224, 224, generator=g), OBS_STATE: torch.randn(2, STATE_DIM, generator=g)}


def smolvla_own_action(policy: SmolVLAPolicy, raw: dict, noise: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """SmolVLA end to end as LeRobot runs it: its pre-processor, then predict_action_chunk (normalized actions)."""
    preprocessor, _ = make_smolvla_pre_post_processors(policy.config, dataset_stats=STATS)
    batch = preprocessor({**{k: v.clone() for k, v in raw.items()}, "task": list(TASKS)})
    normalized_state = batch[OBS_STATE].clone()
    policy.reset()
    return policy.predict_action_chunk(batch, noise=noise.clone()), normalized_state


@pytest.fixture(scope="module")
def vlm_dir(tmp_path_factory) -> Path:
    return write_tiny_vlm(tmp_path_factory.mktemp("tiny_smolvlm"))


@pytest.fixture(scope="module")
def policy(vlm_dir) -> SmolVLAPolicy:
    torch.manual_seed(0)
    return SmolVLAPolicy(tiny_config(vlm_dir)).eval()


@pytest.fixture(scope="module")
def checkpoint(policy, tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("smolvla_ckpt")
    policy.save_pretrained(folder)
    return folder


@pytest.fixture(scope="module")
def backbone(checkpoint) -> SmolVLABackbone:
    return SmolVLABackbone.from_pretrained(str(checkpoint))


def encode(backbone: SmolVLABackbone, raw: dict) -> torch.Tensor:
    return backbone.encode_patches(backbone.preprocess_images(raw[backbone.camera_key]))


def test_grid_and_shapes(backbone, checkpoint):
    assert backbone.grid == PatchGrid(rows=4, cols=4, patch_size=56, image_size=(224, 224))
    assert (backbone.token_dim, backbone.instruction_dim, backbone.chunk_size, backbone.action_dim) == (64, 64, 8, 5)
    tokens = encode(backbone, observation(0))
    assert tokens.shape == (2, 16, 64) and tokens.dtype == torch.float32
    instruction = backbone.encode_instruction(TASKS)
    assert instruction.tokens.shape[:2] == instruction.mask.shape and instruction.tokens.shape[2] == 64
    # words plus SmolVLA's trailing newline, right-padded to the longest
    assert instruction.mask.sum(1).tolist() == [len(t.split()) + 1 for t in TASKS]
    assert instruction.mask[1, -1].item() is False
    assert backbone.reference() == BackboneReference("smolvla", str(checkpoint), None)


def test_smolvla_base_grid_numbers():
    # smolvla_base: SmolVLM2-500M, SigLIP 16-px patches at 512x512, pixel shuffle 4 -> 8x8 = 64 tokens.
    assert patch_grid_for(512, 16, 4, (224, 224)) == PatchGrid(8, 8, 28, (224, 224))
    assert patch_grid_for(512, 16, 4, (256, 256)) == PatchGrid(8, 8, 32, (256, 256))
    with pytest.raises(BackboneError, match="letterboxes"):
        patch_grid_for(512, 16, 4, (480, 640))


def test_tokens_are_row_major_over_the_grid(backbone):
    connector = backbone.vlm.get_vlm_model().connector
    per_side, width = 8, backbone.vlm.vlm.config.vision_config.hidden_size  # 64 px / 8-px SigLIP patches
    hidden = torch.zeros(1, per_side * per_side, width)
    hidden[0, 5 * per_side + 2] = 1.0  # SigLIP patch (row 5, col 2) -> token (row 2, col 1) after 2x2 shuffle
    with torch.no_grad():
        changed = (connector(hidden) != connector(torch.zeros_like(hidden))).any(-1)[0]
    assert changed.nonzero().flatten().tolist() == [2 * backbone.grid.cols + 1]


def test_splice_identity_is_bitwise(policy, backbone):
    raw = observation(1)
    noise = backbone.sample_noise(2, torch.Generator().manual_seed(7))
    expected, state = smolvla_own_action(policy, raw, noise)
    spliced = backbone.decode_actions(encode(backbone, raw), backbone.encode_instruction(TASKS), state, noise=noise)
    assert spliced.shape == (2, 8, ACTION_DIM)
    assert torch.equal(spliced, expected)


def test_splice_identity_with_several_cameras_blank_slots_and_image_special_tokens(vlm_dir):
    torch.manual_seed(1)
    config = tiny_config(vlm_dir, cameras=(FRONT, WRIST), empty_cameras=1, add_image_special_tokens=True)
    policy = SmolVLAPolicy(config).eval()
    with pytest.raises(BackboneError, match="pass camera_key"):
        SmolVLABackbone(policy, BackboneReference("smolvla", "in-memory"))
    with pytest.raises(BackboneError, match="not a camera"):
        SmolVLABackbone(policy, BackboneReference("smolvla", "in-memory"), camera_key="observation.images.top")
    backbone = SmolVLABackbone(policy, BackboneReference("smolvla", "in-memory"), camera_key=WRIST)
    raw = observation(2, camera=WRIST)  # the batch holds the AHEAD camera only, as the adapter feeds SmolVLA
    noise = backbone.sample_noise(2, torch.Generator().manual_seed(8))
    expected, state = smolvla_own_action(policy, raw, noise)
    spliced = backbone.decode_actions(encode(backbone, raw), backbone.encode_instruction(TASKS), state, noise=noise)
    assert torch.equal(spliced, expected)


def test_changing_tokens_or_noise_changes_actions(backbone):
    raw = observation(3)
    images = backbone.preprocess_images(raw[FRONT])
    tokens, instruction, state = backbone.encode_patches(images), backbone.encode_instruction(TASKS), raw[OBS_STATE]
    noise = backbone.sample_noise(2, torch.Generator().manual_seed(9))
    base = backbone.decode_actions(tokens, instruction, state, noise=noise)
    assert torch.equal(backbone.decode_actions(tokens, instruction, state, noise=noise), base)  # deterministic
    shifted = backbone.encode_patches(torch.roll(images, shifts=32, dims=-1))  # the scene moved by half a token
    assert not torch.allclose(backbone.decode_actions(shifted, instruction, state, noise=noise), base)
    edited = tokens.clone()
    edited[:, 5:8] = tokens[:, 0:3]  # a few predicted tokens differ
    assert not torch.allclose(backbone.decode_actions(edited, instruction, state, noise=noise), base)
    assert not torch.allclose(backbone.decode_actions(tokens, instruction, state, noise=torch.randn_like(noise)), base)


def test_gradients_reach_tokens_not_smolvla(backbone):
    raw = observation(4)
    tokens = encode(backbone, raw).requires_grad_(True)
    noise = backbone.sample_noise(2, torch.Generator().manual_seed(10))
    backbone.decode_actions(tokens, backbone.encode_instruction(TASKS), raw[OBS_STATE], noise=noise).sum().backward()
    assert tokens.grad is not None and torch.isfinite(tokens.grad).all() and tokens.grad.abs().sum() > 0
    assert all(p.grad is None and not p.requires_grad for p in backbone.policy.parameters())


def test_frozen_and_never_in_a_wrappers_state_dict(checkpoint):
    backbone = SmolVLABackbone.from_pretrained(str(checkpoint))
    wrapper = nn.Module()
    wrapper.backbone, wrapper.head = backbone, nn.Linear(4, 4)
    assert set(wrapper.state_dict()) == {"head.weight", "head.bias"} and len(list(wrapper.parameters())) == 2
    wrapper.train()
    wrapper.requires_grad_(True)
    assert not any(m.training for m in backbone.policy.modules())
    assert all(not p.requires_grad for p in backbone.policy.parameters())
    before = backbone.policy.model.state_proj.weight.clone()
    state = wrapper.state_dict()
    state["backbone.policy.model.state_proj.weight"] = torch.zeros_like(before)
    wrapper.load_state_dict(state, strict=False)
    assert torch.equal(backbone.policy.model.state_proj.weight, before)
    wrapper.double()  # .to() and friends still reach the frozen VLA
    assert backbone.policy.model.state_proj.weight.dtype == torch.float64


@pytest.mark.parametrize(
    ("images", "message"),
    [
        (torch.rand(1, 224, 224, 3), "channel-last"),
        (torch.rand(1, 3, 128, 128), "224x224"),
        ((torch.rand(1, 3, 224, 224) * 255).to(torch.uint8), "float"),
    ],
)
def test_bad_images_are_named(backbone, images, message):
    with pytest.raises(BackboneError, match=message):
        backbone.preprocess_images(images)


def test_bad_decode_inputs_are_named(backbone):
    raw = observation(5)
    tokens, instruction = encode(backbone, raw), backbone.encode_instruction(TASKS)
    with pytest.raises(BackboneError, match="non-empty instruction"):
        backbone.encode_instruction(["  "])
    with pytest.raises(BackboneError, match="preprocess_images"):
        backbone.encode_patches(raw[FRONT])
    with pytest.raises(BackboneError, match="token grid"):
        backbone.decode_actions(tokens[:, :10], instruction, raw[OBS_STATE])
    with pytest.raises(BackboneError, match="proprioception"):
        backbone.decode_actions(tokens, instruction, None)
    with pytest.raises(BackboneError, match=r"state must be \(B=2, 6\)"):
        backbone.decode_actions(tokens, instruction, raw[OBS_STATE][:, :4])
    with pytest.raises(BackboneError, match="noise must be"):
        backbone.decode_actions(tokens, instruction, raw[OBS_STATE], noise=torch.zeros(2, 8, 5))


def test_letterboxed_camera_is_refused(policy):
    with pytest.raises(BackboneError, match="letterboxed"):
        SmolVLABackbone(policy, BackboneReference("smolvla", "in-memory"), image_size=(224, 300))


def test_wrong_checkpoints_are_named(tmp_path, vlm_dir):
    with pytest.raises(BackboneError, match=r"no config\.json"):
        SmolVLABackbone.from_pretrained(str(tmp_path))
    with pytest.raises(BackboneError, match="Could not load"):
        SmolVLABackbone.from_pretrained(str(tmp_path / "does_not_exist"))
    ACTConfig(device="cpu", push_to_hub=False).save_pretrained(tmp_path / "act")
    with pytest.raises(BackboneError, match="'act' checkpoint"):
        SmolVLABackbone.from_pretrained(str(tmp_path / "act"))
    tiny_config(tmp_path / "no_vlm_here").save_pretrained(tmp_path / "orphan")
    with pytest.raises(BackboneError, match="vlm_model_name"):
        SmolVLABackbone.from_pretrained(str(tmp_path / "orphan"))
    with pytest.raises(BackboneError, match="wraps a SmolVLAPolicy"):
        SmolVLABackbone(nn.Linear(2, 2), BackboneReference("smolvla", "x"))
