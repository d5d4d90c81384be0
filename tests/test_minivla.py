"""The embedded `minivla` VLA and its frozen-backbone adapter (paper Section 3)."""

import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_ahead.backbones import BackboneError
from lerobot_ahead.backbones.minivla_adapter import MiniVLABackbone
from lerobot_ahead.policies.minivla.configuration_minivla import MiniVLAConfig
from lerobot_ahead.policies.minivla.modeling_minivla import MiniVLAPolicy

IMAGE = "observation.images.front"
TASK = "pick up the red cup from the conveyor belt"


def tiny_config(**overrides) -> MiniVLAConfig:
    config = MiniVLAConfig(
        dim_model=32,
        n_heads=2,
        dim_feedforward=64,
        n_encoder_layers=1,
        n_decoder_layers=1,
        device="cpu",
        push_to_hub=False,
        input_features={
            IMAGE: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 224, 224)),
            OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(12,)),
        },
        output_features={ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(5,))},
        **overrides,
    )
    return config


def batch(n: int = 2, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    return {
        IMAGE: torch.rand(n, 3, 224, 224, generator=g),
        OBS_STATE: torch.randn(n, 12, generator=g),
        "task": [TASK] * n,
    }


@pytest.fixture(scope="module")
def policy() -> MiniVLAPolicy:
    torch.manual_seed(0)
    return MiniVLAPolicy(tiny_config()).eval()


def test_shapes_follow_openvla(policy):
    b = batch()
    tokens = policy.model.encode_patches(policy.model.preprocess_images(b[IMAGE]))
    assert tokens.shape == (2, 196, 32)
    assert policy.model.grid.rows == policy.model.grid.cols == 14 and policy.model.grid.patch_size == 16
    assert policy.predict_action_chunk(b).shape == (2, 8, 5)
    assert policy.select_action(b).shape == (2, 5)


def test_splice_identity_is_bitwise(policy, tmp_path):
    policy.save_pretrained(tmp_path)
    backbone = MiniVLABackbone.from_pretrained(str(tmp_path))
    b = batch(seed=1)
    tokens = backbone.encode_patches(backbone.preprocess_images(b[IMAGE]))
    spliced = backbone.decode_actions(tokens, backbone.encode_instruction(b["task"]), b[OBS_STATE])
    assert torch.equal(spliced, policy.predict_action_chunk(b))


def test_changing_tokens_changes_actions(policy):
    b = batch(seed=2)
    images = policy.model.preprocess_images(b[IMAGE])
    tokens = policy.model.encode_patches(images)
    instruction = policy.encode_instruction(b["task"])
    base = policy.model.decode_actions(tokens, instruction, b[OBS_STATE])
    # The same scene shifted by two patches: its content now sits in other tokens.
    shifted = policy.model.encode_patches(torch.roll(images, shifts=32, dims=-1))
    assert not torch.allclose(policy.model.decode_actions(shifted, instruction, b[OBS_STATE]), base)
    # Editing the tokens of a few patches alone changes the action too.
    edited = tokens.clone()
    edited[:, 90:95] = tokens[:, 0:5]
    assert not torch.allclose(policy.model.decode_actions(edited, instruction, b[OBS_STATE]), base)


def test_backbone_is_frozen_and_not_in_the_state_dict(policy, tmp_path):
    policy.save_pretrained(tmp_path)
    backbone = MiniVLABackbone.from_pretrained(str(tmp_path))
    backbone.train()
    assert not backbone.policy.training
    assert all(not p.requires_grad for p in backbone.parameters())
    assert not any(k.startswith("text_encoder") for k in policy.state_dict())


def test_reload_reproduces_actions(policy, tmp_path):
    policy.save_pretrained(tmp_path)
    reloaded = MiniVLAPolicy.from_pretrained(tmp_path).eval()
    b = batch(seed=3)
    assert torch.equal(reloaded.predict_action_chunk(b), policy.predict_action_chunk(b))


def test_training_loss_is_finite_and_masks_padding(policy):
    policy.train()
    b = batch(seed=4)
    b[ACTION] = torch.randn(2, 8, 5)
    b[f"{ACTION}_is_pad"] = torch.zeros(2, 8, dtype=torch.bool)
    loss, info = policy.forward(b)
    b[f"{ACTION}_is_pad"][:, 4:] = True
    b[ACTION][:, 4:] = 1e6  # padded targets must not matter
    masked, _ = policy.forward(b)
    policy.eval()
    assert torch.isfinite(loss) and masked.item() < 100 and "l1_loss" in info


@pytest.mark.parametrize(
    ("images", "message"),
    [
        (torch.rand(1, 224, 224, 3), "channel-last"),
        (torch.rand(1, 3, 128, 128), "224x224"),
        ((torch.rand(1, 3, 224, 224) * 255).to(torch.uint8), "float"),
    ],
)
def test_bad_images_are_named(policy, images, message):
    with pytest.raises(BackboneError, match=message):
        policy.model.preprocess_images(images)


def test_empty_instruction_is_refused(policy):
    b = batch(n=1)
    b["task"] = ["  "]
    with pytest.raises(BackboneError, match="non-empty instruction"):
        policy.predict_action_chunk(b)


def test_wrong_checkpoint_type_and_missing_path(tmp_path):
    with pytest.raises(BackboneError, match=r"no config\.json"):
        MiniVLABackbone.from_pretrained(str(tmp_path))
    with pytest.raises(BackboneError, match="Could not load"):
        MiniVLABackbone.from_pretrained(str(tmp_path / "does_not_exist"))


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="n_action_steps"):
        tiny_config(n_action_steps=9)
    with pytest.raises(ValueError, match="patch_size"):
        tiny_config(image_size=200)


def test_state_dims_limit_what_the_decoder_reads():
    torch.manual_seed(0)
    policy = MiniVLAPolicy(tiny_config(state_dims=[2, 3, 4])).eval()
    b = batch(seed=4)
    base = policy.predict_action_chunk(b)
    moved = {**b, OBS_STATE: b[OBS_STATE].clone()}
    moved[OBS_STATE][:, :2] += 1.0  # TCP x, y: not read
    assert torch.equal(policy.predict_action_chunk(moved), base)
    moved[OBS_STATE][:, 2] += 1.0  # TCP z: read
    assert not torch.allclose(policy.predict_action_chunk(moved), base)
    with pytest.raises(ValueError, match="state_dims"):
        tiny_config(state_dims=[-1])


def test_object_position_loss_trains_the_encoder_and_is_not_an_input():
    key = "observation.privileged.object_position"
    features = {
        IMAGE: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 224, 224)),
        OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(12,)),
        key: PolicyFeature(type=FeatureType.STATE, shape=(3,)),
    }
    torch.manual_seed(0)
    policy = MiniVLAPolicy(_with_inputs(features))
    assert key not in policy.config.input_features  # a training target, never a model input
    b = batch(seed=5)
    b[ACTION] = torch.randn(2, 8, 5)
    _, info = policy.forward(b)
    assert "object_l1_dm" not in info  # no target in the batch: the action loss alone
    b[key] = torch.tensor([[0.5, -0.1, 0.08], [0.55, 0.1, 0.08]])
    total, info = policy.forward(b)
    assert info["object_l1_dm"] > 0
    torch.testing.assert_close(total.item(), info["l1_loss"] + info["object_l1_dm"], rtol=1e-5, atol=1e-5)
    policy.zero_grad()
    tokens = policy.model.encode_patches(policy.model.preprocess_images(b[IMAGE]))
    policy.model.locate_object(tokens).sum().backward()  # the object head reads the patch tokens
    assert policy.model.patch_embed.weight.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="object_position_key"):
        tiny_config(object_position_key="privileged.object_position")


def _with_inputs(features: dict) -> MiniVLAConfig:
    config = tiny_config()
    config.input_features = dict(features)
    return config
