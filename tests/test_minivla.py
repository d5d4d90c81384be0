"""The embedded `minivla` VLA and its frozen-backbone adapter (paper Section 3)."""

import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_ahead.backbones import BackboneError
from lerobot_ahead.backbones.minivla_adapter import MiniVLABackbone, MiniVLAStemBackbone
from lerobot_ahead.policies.minivla.configuration_minivla import MiniVLAConfig
from lerobot_ahead.policies.minivla.modeling_minivla import MiniVLAPolicy
from lerobot_ahead.policies.minivla.transformer import Attention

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
    key = OBJECT_KEY
    features = features_with_object_target()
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


OBJECT_KEY = "observation.privileged.object_position"


def features_with_object_target() -> dict:
    """The policy inputs plus the training-only object position (as the exposed dataset has them)."""
    return {
        IMAGE: PolicyFeature(type=FeatureType.VISUAL, shape=(3, 224, 224)),
        OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(12,)),
        OBJECT_KEY: PolicyFeature(type=FeatureType.STATE, shape=(3,)),
    }


def _with_inputs(features: dict) -> MiniVLAConfig:
    config = tiny_config()
    config.input_features = dict(features)
    return config


def test_relative_object_target_is_the_offset_from_the_raw_tcp():
    key = OBJECT_KEY
    features = features_with_object_target()
    config = _with_inputs(features)
    config.object_position_relative = True
    b = batch(seed=6)
    b[ACTION] = torch.randn(2, 8, 5)
    b[key] = torch.tensor([[0.5, -0.1, 0.08], [0.55, 0.1, 0.08]])
    with pytest.raises(ValueError, match="object_position_relative"):
        MiniVLAPolicy(config).forward(b)  # no dataset statistics: the raw TCP is unknown
    stats = {OBS_STATE: {"mean": torch.full((12,), 0.3), "std": torch.full((12,), 0.2)}}
    torch.manual_seed(0)
    policy = MiniVLAPolicy(config, dataset_stats=stats).eval()  # no dropout: two passes agree
    tokens = policy.model.encode_patches(policy.model.preprocess_images(b[IMAGE]))
    offset = b[key] - (b[OBS_STATE][:, :3] * 0.2 + 0.3)
    expected = 10.0 * torch.nn.functional.l1_loss(policy.model.locate_object(tokens), offset)
    _, info = policy.forward(b)
    torch.testing.assert_close(info["object_l1_dm"], expected.item(), rtol=1e-5, atol=1e-6)


def test_relative_actions_round_trip_through_the_saved_processors(tmp_path):
    """use_relative_actions: training targets are action - state (gripper kept absolute); the saved
    postprocessor adds back the state the preprocessor saw, also after reloading from disk."""
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_ahead.policies.minivla.processor_minivla import make_minivla_pre_post_processors

    config = tiny_config(use_relative_actions=True)
    config.action_feature_names = ["target_x", "target_y", "target_z", "target_yaw", "gripper"]
    stats = {
        OBS_STATE: {"mean": torch.zeros(12), "std": torch.ones(12)},
        ACTION: {"mean": torch.zeros(5), "std": torch.full((5,), 2.0)},
    }
    pre, post = make_minivla_pre_post_processors(config, stats)
    state = torch.arange(12, dtype=torch.float32).unsqueeze(0)
    action = torch.full((1, 8, 5), 10.0)
    out = pre({OBS_STATE: state, ACTION: action, IMAGE: torch.rand(1, 3, 224, 224), "task": [TASK]})
    expected = (action - torch.tensor([0.0, 1.0, 2.0, 3.0, 0.0])) / 2.0  # relative, then normalized
    torch.testing.assert_close(out[ACTION], expected)
    for part in (MiniVLAPolicy(config), pre, post):
        part.save_pretrained(tmp_path)
    config.pretrained_path = str(tmp_path)
    pre, post = make_pre_post_processors(config, pretrained_path=str(tmp_path))
    pre({OBS_STATE: state, IMAGE: torch.rand(1, 3, 224, 224), "task": [TASK]})
    executed = post(torch.ones(1, 5))
    torch.testing.assert_close(executed, torch.tensor([[2.0, 3.0, 4.0, 5.0, 2.0]]))


CELL_CAMERA = {"keypoint_camera_position": [1.2, 0.45, 0.9], "keypoint_camera_target": [0.38, 0.0, 0.22]}


def test_pinhole_grid_puts_the_rendered_cup_in_its_patch():
    """The supervised-keypoint projection against MuJoCo's own render of the conveyor cell (the red cup)."""
    import gymnasium as gym

    from lerobot_ahead.envs.configs import DynConveyorEnvConfig
    from lerobot_ahead.policies.minivla.keypoint_targets import PinholeGrid
    from lerobot_ahead.sim.scene_builder import CameraPose

    pose = CameraPose()
    assert [list(pose.position), list(pose.target)] == list(CELL_CAMERA.values())  # the configs' camera is the cell's
    grid = PinholeGrid(list(pose.position), list(pose.target), pose.fovy_deg, 224, 16)
    torch.testing.assert_close(grid(torch.tensor([pose.target], dtype=torch.float32)), torch.tensor([[6.5, 6.5]]))
    cfg = DynConveyorEnvConfig()
    env = gym.make(cfg.gym_id, disable_env_checker=True, **cfg.gym_kwargs)
    for seed in (3, 4):
        observation, _ = env.reset(seed=seed)
        cup = env.unwrapped.privileged_state().object_position
        row, col = grid(torch.as_tensor(cup[None], dtype=torch.float32))[0].round().int().tolist()
        patch = observation["pixels"]["front"][16 * row : 16 * row + 16, 16 * col : 16 * col + 16].astype(int)
        red = (patch[..., 0] > 100) & (patch[..., 1] < 60) & (patch[..., 2] < 60)
        assert red.sum() >= 10, (seed, row, col)  # the cup's pixels are in the patch it projects to
    env.close()


def test_pinhole_grid_back_projects_onto_a_height_plane():
    """back_project inverts the projection for points at a known height (the geometric keypoint readout)."""
    from lerobot_ahead.policies.minivla.keypoint_targets import PinholeGrid

    grid = PinholeGrid(CELL_CAMERA["keypoint_camera_position"], CELL_CAMERA["keypoint_camera_target"], 60.0, 224, 16)
    points = torch.tensor([[0.45, -0.2, 0.18], [0.3, 0.25, 0.4], [0.6, 0.0, 0.05]])
    torch.testing.assert_close(grid.back_project(grid(points), points[:, 2]), points, atol=1e-5, rtol=0)


def test_supervised_keypoints_train_the_score_maps_towards_object_and_tcp():
    from lerobot_ahead.policies.minivla.keypoint_targets import soft_patch_targets

    target = soft_patch_targets(torch.tensor([[3.0, 9.0], [0.2, 13.4]]), 14, 0.5)
    torch.testing.assert_close(target.sum(-1), torch.ones(2))
    assert target.argmax(-1).tolist() == [3 * 14 + 9, 0 * 14 + 13]
    key = OBJECT_KEY
    features = features_with_object_target()
    config = _with_inputs(features)
    for name, value in CELL_CAMERA.items():
        setattr(config, name, value)
    stats = {OBS_STATE: {"mean": torch.full((12,), 0.3), "std": torch.full((12,), 0.2)}}
    torch.manual_seed(0)
    policy = MiniVLAPolicy(config, dataset_stats=stats).eval()
    b = batch(seed=7)
    b[ACTION] = torch.randn(2, 8, 5)
    b[key] = torch.tensor([[0.5, -0.1, 0.12], [0.55, 0.1, 0.12]])
    total, info = policy.forward(b)
    assert {"kp_object_ce", "kp_tcp_ce", "kp_object_err_patches", "kp_tcp_err_patches"} <= info.keys()
    assert info["kp_object_ce"] > 1.0  # untrained: far from the one-patch target
    rest = info["l1_loss"] + info["object_l1_dm"]
    torch.testing.assert_close(
        total.item(), rest + 0.2 * (info["kp_object_ce"] + info["kp_tcp_ce"]), rtol=1e-5, atol=1e-5
    )
    optimizer = torch.optim.Adam(policy.parameters(), lr=3e-3)
    policy.train()
    for _ in range(30):  # the score maps learn the two fixed targets
        optimizer.zero_grad()
        policy.forward(b)[0].backward()
        optimizer.step()
    _, after = policy.eval().forward(b)
    assert after["kp_object_ce"] < info["kp_object_ce"] - 1.0
    with pytest.raises(ValueError, match="keypoint_camera_target"):
        tiny_config(keypoint_camera_position=[1.0, 0.0, 1.0])


def test_reach_weight_is_a_weighted_mean_of_the_per_sample_l1():
    torch.manual_seed(0)
    policy = MiniVLAPolicy(tiny_config(reach_loss_weight=2.0)).eval()
    b = batch(seed=8)
    b[ACTION] = torch.randn(2, 8, 5)
    _, info = policy.forward(b)
    error = (policy.predict_action_chunk(b) - b[ACTION]).abs().mean(dim=(1, 2))  # per sample
    weight = 1.0 + 2.0 * b[ACTION][:, 0, :2].norm(dim=-1)
    torch.testing.assert_close(info["l1_loss"], ((error * weight).sum() / weight.sum()).item(), rtol=1e-5, atol=1e-6)
    with pytest.raises(ValueError, match="reach_loss_weight"):
        tiny_config(reach_loss_weight=-1.0)


def test_decode_from_object_head_keeps_the_splice_identity_and_reads_the_head(tmp_path):
    torch.manual_seed(0)
    policy = MiniVLAPolicy(tiny_config(decode_from_object_head=True)).eval()
    policy.save_pretrained(tmp_path)
    backbone = MiniVLABackbone.from_pretrained(str(tmp_path))
    b = batch(seed=9)
    tokens = backbone.encode_patches(backbone.preprocess_images(b[IMAGE]))
    spliced = backbone.decode_actions(tokens, backbone.encode_instruction(b["task"]), b[OBS_STATE])
    before = policy.predict_action_chunk(b)
    assert torch.equal(spliced, before)
    with torch.no_grad():
        policy.model.object_head[-1].bias += 0.1  # the located object moves: so does the action
    assert not torch.allclose(policy.predict_action_chunk(b), before)
    with pytest.raises(ValueError, match="decode_from_object_head"):
        tiny_config(decode_from_object_head=True, object_position_key=None)


def _object_input_policy(**overrides) -> tuple[MiniVLAPolicy, dict]:
    config = _with_inputs(features_with_object_target())
    for name, value in {"object_token": True, "dropout": 0.0, **overrides}.items():
        setattr(config, name, value)
    config.__post_init__()
    torch.manual_seed(0)
    policy = MiniVLAPolicy(config)
    b = batch(seed=10)
    b[ACTION] = torch.randn(2, 8, 5)
    b[OBJECT_KEY] = torch.tensor([[0.5, -0.1, 0.08], [0.55, 0.1, 0.08]])
    return policy, b


def test_object_token_keeps_the_splice_identity_and_reads_the_head(tmp_path):
    policy, b = _object_input_policy()
    policy.eval().save_pretrained(tmp_path)
    backbone = MiniVLABackbone.from_pretrained(str(tmp_path))
    tokens = backbone.encode_patches(backbone.preprocess_images(b[IMAGE]))
    spliced = backbone.decode_actions(tokens, backbone.encode_instruction(b["task"]), b[OBS_STATE])
    before = policy.predict_action_chunk(b)
    assert torch.equal(spliced, before)
    with torch.no_grad():
        policy.model.object_head[-1].bias += 0.1  # the located object moves: so does the action
    assert not torch.allclose(policy.predict_action_chunk(b), before)
    with pytest.raises(ValueError, match="object_token"):
        tiny_config(object_token=True, object_position_key=None)


def test_detached_head_gets_no_action_gradient_and_the_teacher_replaces_it():
    policy, b = _object_input_policy(object_head_detach=True, object_position_loss_weight=0.0)
    policy.forward(b)[0].backward()
    assert all(p.grad is None or p.grad.abs().sum() == 0 for p in policy.model.object_head.parameters())
    assert policy.model.object_token.weight.grad.abs().sum() > 0
    policy, b = _object_input_policy(object_position_loss_weight=0.0)  # not detached: the action trains the head
    policy.forward(b)[0].backward()
    assert sum(p.grad.abs().sum() for p in policy.model.object_head.parameters()) > 0
    # teacher probability 1, no noise: the decoder reads the recorded object input, not the head
    policy, b = _object_input_policy(object_teacher_prob=1.0)
    _, info = policy.forward(b)
    tokens = policy.model.encode_patches(policy.model.preprocess_images(b[IMAGE]))
    instruction = policy.encode_instruction(b["task"])
    taught = policy.model.decode_actions(tokens, instruction, b[OBS_STATE], located=b[OBJECT_KEY])
    torch.testing.assert_close(info["l1_loss"], (taught - b[ACTION]).abs().mean().item(), rtol=1e-5, atol=1e-6)
    for bad in ({"object_teacher_prob": 1.5}, {"object_teacher_noise_m": -0.01}):
        with pytest.raises(ValueError, match="object_teacher"):
            tiny_config(object_token=True, **bad)
    with pytest.raises(ValueError, match="object_token=true or"):
        tiny_config(object_teacher_prob=0.5)


def test_attention_object_head_reads_the_tokens_without_keypoints(tmp_path):
    policy, b = _object_input_policy(object_head_type="attention", n_keypoints=0, decode_from_object_head=True)
    _, info = policy.forward(b)
    assert info["object_l1_dm"] > 0
    policy.zero_grad()
    tokens = policy.model.encode_patches(policy.model.preprocess_images(b[IMAGE]))
    policy.model.locate_object(tokens).sum().backward()
    assert policy.model.patch_embed.weight.grad.abs().sum() > 0  # the head reads the patch tokens
    policy.eval().save_pretrained(tmp_path)
    backbone = MiniVLABackbone.from_pretrained(str(tmp_path))
    tokens = backbone.encode_patches(backbone.preprocess_images(b[IMAGE]))
    spliced = backbone.decode_actions(tokens, backbone.encode_instruction(b["task"]), b[OBS_STATE])
    assert torch.equal(spliced, policy.predict_action_chunk(b))  # the splice identity holds with this head too
    with torch.no_grad():
        policy.model.object_head.out.bias += 0.5
    assert not torch.allclose(policy.predict_action_chunk(b), spliced)
    with pytest.raises(ValueError, match="object_head_type"):
        tiny_config(object_head_type="mlp")


def test_voting_head_places_points_inside_patches_and_learns_the_projections(tmp_path):
    """object_head_type=votes: a token's vote is relative to its own patch centre, so with every score on one
    patch the voted point is that centre plus the token's vote; trained on the projections it moves towards
    them, and the splice identity still holds."""
    from lerobot_ahead.policies.minivla.modeling_minivla import ObjectVotingHead

    config = _with_inputs(features_with_object_target())
    for name, value in {**CELL_CAMERA, "object_head_type": "votes", "n_keypoints": 0, "object_token": True}.items():
        setattr(config, name, value)
    config.dropout = 0.0
    config.__post_init__()
    stats = {OBS_STATE: {"mean": torch.full((12,), 0.3), "std": torch.full((12,), 0.2)}}
    torch.manual_seed(0)
    policy = MiniVLAPolicy(config, dataset_stats=stats)
    head = policy.model.object_head
    assert isinstance(head, ObjectVotingHead)
    tokens = torch.randn(1, 196, config.dim_model)
    with torch.no_grad():
        head.score.weight.zero_()
        head.score.bias.zero_()
        head.vote.weight.zero_()
        head.vote.bias.copy_(torch.tensor([0.25, -0.5, 0.0, 0.0]))
        uniform = head.points(tokens)  # every token votes 0.25 / -0.5 from its centre: the grid's mean, shifted
    torch.testing.assert_close(uniform, torch.tensor([[[6.75, 6.0], [6.5, 6.5]]]))
    b = batch(seed=7)
    b[ACTION] = torch.randn(2, 8, 5)
    b[OBJECT_KEY] = torch.tensor([[0.5, -0.1, 0.12], [0.55, 0.1, 0.12]])
    torch.manual_seed(0)
    policy = MiniVLAPolicy(config, dataset_stats=stats)
    _, info = policy.eval().forward(b)
    assert {"vote_object_l1_patches", "vote_tcp_l1_patches", "kp_object_ce"} <= info.keys()
    optimizer = torch.optim.Adam(policy.parameters(), lr=3e-3)
    policy.train()
    for _ in range(30):
        optimizer.zero_grad()
        policy.forward(b)[0].backward()
        optimizer.step()
    _, after = policy.eval().forward(b)
    assert after["vote_object_l1_patches"] < info["vote_object_l1_patches"] / 2
    policy.save_pretrained(tmp_path)
    backbone = MiniVLABackbone.from_pretrained(str(tmp_path))
    tokens = backbone.encode_patches(backbone.preprocess_images(b[IMAGE]))
    spliced = backbone.decode_actions(tokens, backbone.encode_instruction(b["task"]), b[OBS_STATE])
    assert torch.equal(spliced, policy.predict_action_chunk(b))
    with pytest.raises(ValueError, match="object_head_type=votes"):
        tiny_config(object_head_type="votes", object_position_key=OBJECT_KEY)


def spliced_chunk(policy: MiniVLAPolicy, b: dict, tmp_path) -> torch.Tensor:
    """The action chunk of ``policy`` saved and reloaded as a frozen backbone, decoded from its own tokens."""
    policy.save_pretrained(tmp_path)
    backbone = MiniVLABackbone.from_pretrained(str(tmp_path))
    tokens = backbone.encode_patches(backbone.preprocess_images(b[IMAGE]))
    return backbone.decode_actions(tokens, backbone.encode_instruction(b["task"]), b[OBS_STATE])


def test_conv_stem_keeps_the_grid_the_splice_identity_and_batch_independence(tmp_path):
    """patch_stem=conv: four stride-2 convolutions give the same 14x14 grid of 16x16 patches; GroupNorm keeps a
    token independent of the other images in the batch (the splice identity would break with BatchNorm)."""
    torch.manual_seed(0)
    policy = MiniVLAPolicy(tiny_config(patch_stem="conv")).eval()
    b = batch(n=3, seed=9)
    pixels = policy.model.preprocess_images(b[IMAGE])
    tokens = policy.model.encode_patches(pixels)
    assert tokens.shape == (3, 196, 32)
    torch.testing.assert_close(policy.model.encode_patches(pixels[1:2]), tokens[1:2], rtol=1e-5, atol=1e-5)
    shifted = pixels.clone()
    shifted[:, :, :16, :16] = 0.0  # only the top-left patch's pixels change: the stem's 31-px receptive field
    with torch.no_grad():  # reaches the neighbouring patches' features, no further
        moved = (policy.model.patch_embed(shifted) - policy.model.patch_embed(pixels))[0].abs().sum(dim=0)
    assert moved[0, 0] > 0 and moved[1, 1] > 0 and moved[2:].sum() == 0 and moved[:, 2:].sum() == 0
    assert torch.equal(spliced_chunk(policy, b, tmp_path), policy.predict_action_chunk(b))
    with pytest.raises(ValueError, match="patch_stem"):
        tiny_config(patch_stem="resnet")
    with pytest.raises(ValueError, match="patch_stem=conv"):
        tiny_config(patch_stem="conv", patch_size=14)


def test_stem_cut_keeps_the_splice_identity_and_gives_local_tokens(tmp_path):
    """minivla_stem: the tokens are the stem's per-patch features, the encoder is part of the decoder; the action
    is the unwrapped policy's, bit for bit, and a change inside one patch moves only that patch's and its
    neighbours' tokens (after the global encoder it moves every token)."""
    torch.manual_seed(0)
    policy = MiniVLAPolicy(tiny_config(patch_stem="conv")).eval()
    b = batch(n=2, seed=5)
    policy.save_pretrained(tmp_path)
    stem, full = MiniVLAStemBackbone.from_pretrained(str(tmp_path)), MiniVLABackbone.from_pretrained(str(tmp_path))
    assert stem.reference().adapter == "minivla_stem" and full.reference().adapter == "minivla"
    pixels = stem.preprocess_images(b[IMAGE])
    tokens = stem.encode_patches(pixels)
    assert tokens.shape == (2, 196, 32)
    chunk = stem.decode_actions(tokens, stem.encode_instruction(b["task"]), b[OBS_STATE])
    assert torch.equal(chunk, policy.predict_action_chunk(b))
    shifted = pixels.clone()
    shifted[:, :, 96:112, 96:112] = 0.0  # the pixels of patch (6, 6) only
    moved = (stem.encode_patches(shifted) - tokens).abs().sum(-1)[0].view(14, 14)
    assert moved[6, 6] > 0
    moved[5:8, 5:8] = 0.0
    assert moved.sum() == 0  # nothing beyond the neighbouring patches
    assert ((full.encode_patches(shifted) - full.encode_patches(pixels)).abs().sum(-1) > 0).all()
    with pytest.raises(BackboneError, match=r"minivla decodes a \(196, 32\) token grid"):
        stem.decode_actions(tokens[:, :10], stem.encode_instruction(b["task"]), b[OBS_STATE])
    MiniVLAPolicy(tiny_config()).save_pretrained(tmp_path / "linear")
    with pytest.raises(BackboneError, match="patch_stem=conv"):
        MiniVLAStemBackbone.from_pretrained(str(tmp_path / "linear"))


def test_state_reading_vote_readout_changes_with_the_state_and_keeps_the_splice_identity(tmp_path):
    """vote_readout_reads_state: the same image with the hand at another height gives another offset (the
    readout sees the proprioception), the points themselves stay the tokens'; decoding spliced tokens still
    equals the policy's own action."""
    config = _with_inputs(features_with_object_target())
    votes = {"object_head_type": "votes", "n_keypoints": 0, "object_token": True, "vote_readout_reads_state": True}
    for name, value in {**CELL_CAMERA, **votes, "decode_from_object_head": True}.items():
        setattr(config, name, value)
    config.__post_init__()
    stats = {OBS_STATE: {"mean": torch.full((12,), 0.3), "std": torch.full((12,), 0.2)}}
    torch.manual_seed(0)
    policy = MiniVLAPolicy(config, dataset_stats=stats).eval()
    b = batch(seed=11)
    tokens = policy._patch_tokens(b)
    state = b[OBS_STATE]
    raised = state.clone()
    raised[:, 2] += 1.0
    with torch.no_grad():
        here, there = policy.model.locate_object(tokens, state), policy.model.locate_object(tokens, raised)
    assert not torch.allclose(here, there)
    with pytest.raises(ValueError, match="reads the state"):
        policy.model.locate_object(tokens)
    b[ACTION] = torch.randn(2, 8, 5)
    b[OBJECT_KEY] = torch.tensor([[0.5, -0.1, 0.12], [0.55, 0.1, 0.12]])
    policy.train().forward(b)[0].backward()
    assert policy.model.object_head.context_query.grad.abs().sum() > 0
    policy.eval()
    assert torch.equal(spliced_chunk(policy, b, tmp_path), policy.predict_action_chunk(b))
    with pytest.raises(ValueError, match="vote_readout_reads_state"):
        tiny_config(vote_readout_reads_state=True)


def _camera_readout_policy(**overrides) -> MiniVLAPolicy:
    config = _with_inputs(features_with_object_target())
    votes = {"object_head_type": "votes", "n_keypoints": 0, "object_token": True, "object_position_relative": True}
    for name, value in {**CELL_CAMERA, **votes, "vote_readout": "camera", **overrides}.items():
        setattr(config, name, value)
    config.__post_init__()
    stats = {
        OBS_STATE: {"mean": torch.full((12,), 0.3), "std": torch.full((12,), 0.2)},
        OBJECT_KEY: {"mean": torch.tensor([0.5, 0.0, 0.11]), "std": torch.full((3,), 0.1)},
    }
    torch.manual_seed(0)
    return MiniVLAPolicy(config, dataset_stats=stats)


def test_camera_readout_recovers_the_offset_on_the_line_of_sight_and_under_camera_jitter(monkeypatch):
    """vote_readout=camera: with the voted points at the true projections (plus one common image shift, the
    episode's camera jitter) and the true height, the offset is exact, also with the hand on the cup's camera
    ray, where the two points coincide and the MLP readout reads "at the cup"."""
    policy = _camera_readout_policy()
    head = policy.model.object_head
    cup = torch.tensor([[0.45, -0.05, 0.11], [0.40, 0.08, 0.07]])
    eye = torch.tensor(CELL_CAMERA["keypoint_camera_position"])
    tcp = torch.stack([cup[0] + 0.3 * (eye - cup[0]) / (eye - cup[0]).norm(), cup[1] + torch.tensor([0.1, -0.05, 0.2])])
    shift = torch.tensor([0.3, -0.2])
    points = torch.stack([head.camera(cup), head.camera(tcp)], dim=1) + shift  # (B, 2, 2)
    assert torch.allclose(points[0, 0], points[0, 1], atol=1e-4)  # the hand on the cup's line of sight
    monkeypatch.setattr(head, "points", lambda tokens: points)
    monkeypatch.setattr(head, "object_height", lambda tokens: cup[:, 2])
    state = torch.zeros(2, 12)
    state[:, :3] = (tcp - 0.3) / 0.2
    offset = policy.model.locate_object(torch.zeros(2, 196, 32), state)
    torch.testing.assert_close(offset, cup - tcp, atol=1e-5, rtol=0)


def test_camera_readout_trains_votes_and_height_keeps_its_statistics_and_the_splice_identity(tmp_path):
    """The head's TCP statistics and height start come from the dataset statistics and are saved with the weights
    (eval builds the policy without the dataset); the offset loss reaches the height vote; splice identity holds."""
    policy = _camera_readout_policy()
    head = policy.model.object_head
    assert torch.equal(head.tcp_mean, torch.full((3,), 0.3)) and torch.equal(head.tcp_std, torch.full((3,), 0.2))
    assert head.height.bias.item() == pytest.approx(1.1)
    assert not hasattr(head, "readout")
    b = batch(seed=5)
    b[ACTION] = torch.randn(2, 8, 5)
    b[OBJECT_KEY] = torch.tensor([[0.5, -0.1, 0.12], [0.55, 0.1, 0.08]])
    loss, _ = policy.train().forward(b)
    loss.backward()
    assert head.height.weight.grad.abs().sum() > 0 and head.vote.weight.grad.abs().sum() > 0
    policy.save_pretrained(tmp_path / "saved")
    loaded = MiniVLAPolicy.from_pretrained(tmp_path / "saved").eval()
    assert torch.equal(loaded.model.object_head.tcp_mean, head.tcp_mean)
    assert torch.equal(loaded.model.object_head.tcp_std, head.tcp_std)
    policy.eval()
    assert torch.equal(loaded.predict_action_chunk(b), policy.predict_action_chunk(b))
    assert torch.equal(spliced_chunk(policy, b, tmp_path), policy.predict_action_chunk(b))
    with pytest.raises(ValueError, match="vote_readout=camera"):
        _camera_readout_policy(object_position_relative=False)
    with pytest.raises(ValueError, match="vote_readout"):
        tiny_config(vote_readout="depth")


def test_gripper_levels_snap_the_executed_gripper_after_the_absolute_step_and_survive_reloading(tmp_path):
    """gripper_levels: the saved postprocessor snaps the (absolute) gripper command to the nearest level and
    leaves the other dimensions alone; a dataset without a "gripper" action and bad levels are refused by name."""
    from lerobot.policies.factory import make_pre_post_processors

    from lerobot_ahead.policies.minivla.processor_minivla import make_minivla_pre_post_processors
    from lerobot_ahead.policies.processor_pipelines import GripperLevelsProcessorStep

    config = tiny_config(use_relative_actions=True, gripper_levels=[0.0, 0.2, 1.0])
    config.action_feature_names = ["target_x", "target_y", "target_z", "target_yaw", "gripper"]
    stats = {
        OBS_STATE: {"mean": torch.zeros(12), "std": torch.ones(12)},
        ACTION: {"mean": torch.zeros(5), "std": torch.ones(5)},
    }
    pre, post = make_minivla_pre_post_processors(config, stats)
    for part in (MiniVLAPolicy(config), pre, post):
        part.save_pretrained(tmp_path)
    config.pretrained_path = str(tmp_path)
    pre, post = make_pre_post_processors(config, pretrained_path=str(tmp_path))
    assert any(isinstance(step, GripperLevelsProcessorStep) for step in post.steps)
    state = torch.arange(12, dtype=torch.float32).unsqueeze(0)
    executed = []
    for gripper in (0.08, 0.43, 0.61, 1.3):
        pre({OBS_STATE: state, IMAGE: torch.rand(1, 3, 224, 224), "task": [TASK]})
        executed.append(post(torch.tensor([[0.5, 0.5, 0.5, 0.5, gripper]])))
    torch.testing.assert_close(torch.cat(executed)[:, :4], torch.tensor([[0.5, 1.5, 2.5, 3.5]]).expand(4, 4))
    assert torch.cat(executed)[:, 4].tolist() == pytest.approx([0.0, 0.2, 1.0, 1.0])
    config.action_feature_names = ["target_x", "target_y", "target_z", "target_yaw", "suction"]
    with pytest.raises(ValueError, match="gripper_levels"):
        make_minivla_pre_post_processors(config, stats)
    with pytest.raises(ValueError, match="gripper_levels"):
        tiny_config(gripper_levels=[1.0, 0.0])


def test_attention_height_reads_all_tokens_and_its_loss_is_logged():
    """camera_height=attention: the height comes from a learned query over every token (a token far from the
    cup moves it), and with camera_height_loss_weight the height's own L1 is logged and in the loss."""
    policy = _camera_readout_policy(camera_height="attention", camera_height_loss_weight=1.0)
    head = policy.model.object_head
    tokens = torch.randn(2, 196, policy.config.dim_model)
    moved = tokens.clone()
    moved[:, 0] += 3.0
    with torch.no_grad():
        assert not torch.allclose(head.object_height(tokens), head.object_height(moved))
    b = batch(seed=7)
    b[ACTION] = torch.randn(2, 8, 5)
    b[OBJECT_KEY] = torch.tensor([[0.5, -0.1, 0.12], [0.55, 0.1, 0.08]])
    loss, logs = policy.train().forward(b)
    loss.backward()
    assert logs["height_l1_cm"] > 0 and head.height_query.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="camera_height"):
        tiny_config(camera_height="belt")


def test_vote_difference_loss_ignores_a_common_image_shift(monkeypatch):
    """vote_difference_loss_weight: voted points off their (nominal) projections by one common shift, as this
    episode's camera jitter puts them, cost nothing in the difference L1 while each point's own L1 sees it."""
    policy = _camera_readout_policy(vote_difference_loss_weight=1.0)
    head = policy.model.object_head
    b = batch(seed=3)
    b[ACTION] = torch.randn(2, 8, 5)
    b[OBJECT_KEY] = torch.tensor([[0.5, -0.1, 0.12], [0.55, 0.1, 0.08]])
    tcp = policy._raw_tcp(b[OBS_STATE])
    projected = torch.stack([head.camera(b[OBJECT_KEY]), head.camera(tcp)], dim=1)
    monkeypatch.setattr(head, "points", lambda tokens: projected + torch.tensor([0.4, -0.3]))
    tokens = policy._patch_tokens(b)
    _, _, logs = policy._keypoint_loss(tokens, b[OBJECT_KEY], tcp)
    assert logs["vote_difference_l1_patches"] == pytest.approx(0.0, abs=1e-5)
    assert logs["vote_object_l1_patches"] == pytest.approx(0.7, abs=1e-4)
    with pytest.raises(ValueError, match="vote_difference_loss_weight"):
        tiny_config(vote_difference_loss_weight=1.0)


def test_attention_dropout_is_its_own_rate_and_defaults_to_dropout():
    """attention_dropout (None: ``dropout``) reaches every attention of the encoder, decoder and object head; the
    residual branches keep ``dropout``. Training with it at 0 drops only the attention maps' noise: two training
    forwards then differ (residual dropout) and an eval forward is the same whatever the rates."""
    rates = {
        name: {m.dropout for m in MiniVLAPolicy(tiny_config(**kw)).modules() if isinstance(m, Attention)}
        for name, kw in (("default", {}), ("zero", {"attention_dropout": 0.0}))
    }
    assert rates == {"default": {0.1}, "zero": {0.0}}
    torch.manual_seed(0)
    policy = MiniVLAPolicy(tiny_config(attention_dropout=0.0))
    assert {m.p for m in policy.modules() if isinstance(m, torch.nn.Dropout)} == {0.1}
    b = batch(n=2, seed=3)
    pixels = policy.model.preprocess_images(b[IMAGE])
    policy.train()
    assert not torch.equal(policy.model.encode_patches(pixels), policy.model.encode_patches(pixels))
    policy.eval()
    reference = MiniVLAPolicy(tiny_config()).eval()
    reference.load_state_dict(policy.state_dict())
    assert torch.equal(reference.model.encode_patches(pixels), policy.model.encode_patches(pixels))
    for bad in (-0.1, 1.0):
        with pytest.raises(ValueError, match="attention_dropout"):
            tiny_config(attention_dropout=bad)
