"""The AHEAD policy's components and the policy around a tiny frozen minivla (paper Section 4, App. A)."""

import math

import pytest
import torch
from lerobot.configs import FeatureType, PolicyFeature
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_ahead.backbones import BackboneError
from lerobot_ahead.datasets.token_cache import OBS_VLA_TOKENS
from lerobot_ahead.policies.ahead.configuration_ahead import DYNAMICS_RUNTIMES, AheadConfig
from lerobot_ahead.policies.ahead.decoder import FeatureAlignment, splice
from lerobot_ahead.policies.ahead.dynamics import FlowMatchingDynamics, RolloutStep, kinematic_velocity
from lerobot_ahead.policies.ahead.halting import halting_horizon, sample_variance
from lerobot_ahead.policies.ahead.modeling_ahead import AheadInputError, AheadPolicy
from lerobot_ahead.policies.ahead.motion_buffer import MotionBufferError
from lerobot_ahead.policies.ahead.saliency import dilate, select_tokens

IMAGE = "observation.images.front"
VELOCITY, ACCELERATION = "observation.motion.front.velocity", "observation.motion.front.acceleration"
TASK = "pick up the red cup from the conveyor belt"
TOKEN_DIM = 32


def token_dataset_features() -> dict[str, dict]:
    """LeRobotDataset features of a tiny token-cached AHEAD training set (tokens, motion, state, action)."""
    vector = {"dtype": "float32", "names": None}
    return {
        OBS_VLA_TOKENS: {**vector, "shape": (196 * TOKEN_DIM,)},
        VELOCITY: {**vector, "shape": (392,)},
        ACCELERATION: {**vector, "shape": (392,)},
        OBS_STATE: {**vector, "shape": (12,)},
        ACTION: {**vector, "shape": (5,)},
    }


# ----- components -----
def test_flow_matching_time_convention_noise_at_zero_data_at_one():
    """tau=0 is noise, tau=1 data; Euler integration of the exact field lands on the data point."""
    torch.manual_seed(0)
    dyn = FlowMatchingDynamics(latent_dim=8, grid=(14, 14), hidden=16, blocks=1, condition_dim=8)
    target = torch.randn(3, 8)
    # the exact conditional velocity of the straight path towards `target`: (x1 - x) / (1 - tau)
    dyn.velocity = lambda x, tau, previous, condition, **_: (target - x) / (1 - tau[:, None])  # type: ignore[method-assign]
    sample = dyn.sample(torch.zeros(3, 8), torch.zeros(3, 8), steps=5)
    assert torch.allclose(sample, target, atol=1e-5)
    # the training target is x1 - x0 on x_tau = (1 - tau) x0 + tau x1: a network returning it has zero loss
    torch.manual_seed(1)
    noise = torch.randn(3, 8)
    torch.manual_seed(1)
    dyn.velocity = lambda x, tau, previous, condition, **_: target - noise  # type: ignore[method-assign]
    loss, estimate = dyn.loss(target, torch.zeros(3, 8), torch.zeros(3, 8))
    assert torch.allclose(loss, torch.zeros(3), atol=1e-10)
    assert torch.allclose(estimate, target, atol=1e-5)


def test_flow_from_the_previous_latent_starts_there_and_regresses_the_change():
    """``flow_source=previous_latent``: x_0 = z_prev + sigma eps, so a field that is zero gives persistence."""
    torch.manual_seed(0)
    dyn = FlowMatchingDynamics(
        latent_dim=8, grid=(14, 14), hidden=16, blocks=1, condition_dim=8, source="previous_latent", source_noise=0.0
    )
    previous, target = torch.randn(3, 8), torch.randn(3, 8)
    dyn.velocity = lambda x, tau, previous, condition, **_: torch.zeros_like(x)  # type: ignore[method-assign]
    assert torch.equal(dyn.sample(previous, torch.zeros(3, 8), steps=5), previous)
    # the regressed velocity is the change x_1 - x_0 = target - previous: a zero field's loss is its square
    loss, _ = dyn.loss(target, previous, torch.zeros(3, 8))
    assert torch.allclose(loss, (target - previous).pow(2).mean(-1), atol=1e-6)
    # ... and the exact field of the straight path lands on the target from the previous latent
    dyn.velocity = lambda x, tau, previous, condition, **_: (target - x) / (1 - tau[:, None])  # type: ignore[method-assign]
    assert torch.allclose(dyn.sample(previous, torch.zeros(3, 8), steps=5), target, atol=1e-5)
    # with source noise the start is spread around the previous latent, not around 0
    noisy = FlowMatchingDynamics(8, (14, 14), 16, 1, 8, source="previous_latent", source_noise=0.1)
    start = noisy.start(previous, torch.randn(3, 8))
    assert 0 < (start - previous).abs().max() < 0.6
    with pytest.raises(ValueError, match="flow source 'data' is not known"):
        FlowMatchingDynamics(8, (14, 14), source="data")


def test_kinematic_update_is_constant_acceleration():
    v0, a = torch.tensor([[10.0, -5.0]]), torch.tensor([[30.0, 60.0]])
    assert torch.allclose(kinematic_velocity(v0, a, 3, 1 / 30), torch.tensor([[13.0, 1.0]]))


def test_halting_stops_at_first_exceedance_else_k_max():
    u = torch.tensor([[0.1, 0.5, 0.9, 0.2], [0.1, 0.1, 0.1, 0.1]])
    assert halting_horizon(u, 0.4, 10).tolist() == [2, 10]
    assert halting_horizon(u, None, 4).tolist() == [4, 4]
    same = torch.ones(2, 5, 8)
    assert torch.equal(sample_variance(same), torch.zeros(2))
    spread = torch.stack([torch.zeros(8), torch.full((8,), 2.0)])[None]  # two samples, distance 1 to the mean
    assert math.isclose(sample_variance(spread).item(), 1.0)


def test_variable_selection_is_batched_with_masks():
    scores = torch.tensor([[0.9, 0.1, 0.5, 0.3], [0.1, 0.1, 0.1, 0.1], [0.3, 0.8, 0.7, 0.6]])
    selected = scores > 0.2
    sel = select_tokens(scores, selected, max_tokens=8)
    assert sel.index.shape == (3, 4)  # width = the largest selection
    assert sel.counts.tolist() == [3, 0, 4]
    assert sel.index[0, :3].tolist() == [0, 2, 3]  # most salient first
    assert sel.index[2].tolist() == [1, 2, 3, 0]
    capped = select_tokens(scores, selected, max_tokens=2)
    assert capped.counts.tolist() == [2, 0, 2] and capped.index[2].tolist() == [1, 2]


def test_dilation_grows_one_token_on_the_grid():
    mask = torch.zeros(1, 196)
    mask[0, 5 * 14 + 5] = 1.0
    grown = dilate(mask, (14, 14), 1).view(14, 14)
    assert grown.sum() == 9 and grown[4:7, 4:7].eq(1).all()


def test_splice_keeps_unselected_tokens():
    current = torch.randn(2, 6, 4)
    predicted = torch.randn(2, 2, 4)
    index = torch.tensor([[1, 4], [0, 3]])
    keep = torch.tensor([[True, True], [True, False]])
    out = splice(current, predicted, index, keep)
    assert torch.equal(out[0, 1], predicted[0, 0]) and torch.equal(out[0, 4], predicted[0, 1])
    assert torch.equal(out[1, 0], predicted[1, 0]) and torch.equal(out[1, 3], current[1, 3])
    untouched = [0, 2, 3, 5]
    assert torch.equal(out[0, untouched], current[0, untouched])


def test_untrained_alignment_is_identity():
    tokens = torch.randn(2, 5, 16)
    assert torch.equal(FeatureAlignment(16, 8)(tokens), tokens)


# ----- the policy -----
def ahead_config(backbone_path: str, **overrides) -> AheadConfig:
    features = {
        OBS_VLA_TOKENS: PolicyFeature(type=FeatureType.STATE, shape=(196 * TOKEN_DIM,)),
        VELOCITY: PolicyFeature(type=FeatureType.STATE, shape=(392,)),
        ACCELERATION: PolicyFeature(type=FeatureType.STATE, shape=(392,)),
        OBS_STATE: PolicyFeature(type=FeatureType.STATE, shape=(12,)),
    }
    small = {"encoder_layers": 1, "encoder_dim": 32, "encoder_heads": 2, "encoder_ff_dim": 64, "latent_dim": 16}
    small |= {"dynamics_hidden": 32, "motion_condition_dim": 16, "decoder_hidden": 32, "alignment_hidden": 16}
    small |= {"saliency_dim": 16, "saliency_heads": 2, "k_train": 3, "max_selected_tokens": 24, "tau_flow": 3.0}
    return AheadConfig(
        backbone_path=backbone_path,
        device="cpu",
        push_to_hub=False,
        input_features=features,
        output_features={ACTION: PolicyFeature(type=FeatureType.ACTION, shape=(5,))},
        **(small | overrides),
    )


def training_batch(b: int = 3, t: int = 4, seed: int = 0) -> dict:
    g = torch.Generator().manual_seed(seed)
    velocity = torch.zeros(b, t, 196, 2)
    velocity[:, :, 80:90] = 30.0  # a moving object: above tau_flow
    return {
        OBS_VLA_TOKENS: torch.randn(b, t, 196 * TOKEN_DIM, generator=g),
        VELOCITY: velocity.flatten(2),
        ACCELERATION: torch.zeros(b, t, 392),
        OBS_STATE: torch.randn(b, t, 12, generator=g),
        f"{OBS_VLA_TOKENS}_is_pad": torch.tensor([[False] * t] * (b - 1) + [[False] * (t - 1) + [True]]),
        "task": [TASK] * b,
    }


def observation(seed: int = 0, n: int = 2) -> dict:
    g = torch.Generator().manual_seed(seed)
    return {IMAGE: torch.rand(n, 3, 224, 224, generator=g), OBS_STATE: torch.randn(n, 12, generator=g), "task": TASK}


@pytest.fixture(scope="module")
def policy(backbone_path) -> AheadPolicy:
    torch.manual_seed(0)
    return AheadPolicy(ahead_config(backbone_path))


def test_frozen_backbone_is_outside_the_optimizer_and_checkpoint(policy):
    assert all(not p.requires_grad for p in policy.backbone.parameters())
    assert not any(k.startswith("backbone") for k in policy.state_dict())
    trainable = {id(p) for p in policy.get_optim_params()}
    assert trainable == {id(p) for n, p in policy.model.named_parameters() if not n.startswith("alignment")}
    policy.train()
    assert not any(module.training for module in policy.backbone.modules())
    names = [name for name, _, _ in policy.parameter_table()]
    assert names == ["encoder", "dynamics", "decoder", "saliency", "alignment"]


def test_world_model_stage_trains_all_but_alignment(policy):
    policy.set_stage("world_model")
    policy.zero_grad()
    loss, info = policy.forward(training_batch())
    assert torch.isfinite(loss)
    assert {"flow_matching", "reconstruction", "autoencoding", "saliency"} <= set(info)
    loss.backward()
    for name, param in policy.model.named_parameters():
        if name.startswith("alignment"):
            assert param.grad is None
    assert policy.model.encoder.input.weight.grad.abs().sum() > 0
    assert policy.model.dynamics.input_x.weight.grad.abs().sum() > 0
    assert policy.model.saliency.query.weight.grad.abs().sum() > 0


def test_alignment_stage_trains_only_alignment(policy):
    policy.set_stage("alignment")
    policy.zero_grad()
    loss, _ = policy.forward(training_batch())
    loss.backward()
    grads = {n: p.grad for n, p in policy.model.named_parameters() if p.grad is not None}
    assert grads and all(n.startswith("alignment") for n in grads)
    assert policy.model.alignment.net[-1].weight.grad.abs().sum() > 0
    policy.set_stage("world_model")


def test_world_model_action_term_adds_the_decoders_error_with_gradient_into_the_world_model(backbone_path):
    """world_model_action_loss_weight: loss = the paper's terms + W * the action-space term, whose gradient
    reaches the world model's decoder and dynamics but neither the alignment layer nor the frozen VLA."""
    losses, infos = [], []
    for weight in (0.0, 2.0):
        torch.manual_seed(0)
        policy = AheadPolicy(ahead_config(backbone_path, world_model_action_loss_weight=weight))
        policy.set_stage("world_model")
        torch.manual_seed(1)
        loss, info = policy.forward(training_batch())
        losses.append(loss)
        infos.append(info)
    assert "action" not in infos[0] and infos[1]["action"] > 0
    assert infos[1]["reconstruction"] == pytest.approx(infos[0]["reconstruction"])
    assert losses[1].item() == pytest.approx(losses[0].item() + 2.0 * infos[1]["action"], rel=1e-5)
    action_only = policy.world_model_action_term  # the term alone, on the stage's estimates
    batch = training_batch()
    tokens, velocity, acceleration, valid = policy._training_tensors(batch)
    instruction = policy.instruction(batch)
    state = batch[OBS_STATE]

    def term(estimates, selection):
        return action_only(estimates, selection, tokens, valid, instruction, state)

    policy.zero_grad()
    out = policy.model.world_model_losses(tokens, velocity, acceleration, valid, instruction, action_term=term)
    out["action"].backward()
    assert policy.model.decoder.net[-1].weight.grad.abs().sum() > 0
    assert policy.model.dynamics.input_x.weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in policy.model.alignment.parameters())
    assert all(p.grad is None for p in policy.backbone.parameters())
    with pytest.raises(ValueError, match="world_model_action_loss_weight"):
        ahead_config(backbone_path, world_model_action_loss_weight=-1.0)


def test_still_hand_targets_drop_the_futures_whose_hand_moved(backbone_path):
    """still_hand_targets_cm: a batch whose hand holds still trains exactly as without it; one whose hand moves
    every frame leaves no future target (the flow-matching and reconstruction terms are empty)."""
    held = training_batch()
    held[OBS_STATE] = held[OBS_STATE][:, :1].expand_as(held[OBS_STATE]).clone()
    moving = training_batch()
    moving[OBS_STATE] = moving[OBS_STATE] + 10.0 * torch.arange(4.0)[None, :, None]  # normalized units
    infos = {}
    for name, cm in (("all", None), ("still", 1.0)):
        torch.manual_seed(0)
        policy = AheadPolicy(ahead_config(backbone_path, still_hand_targets_cm=cm))
        for label, batch in (("held", held), ("moving", moving)):
            torch.manual_seed(1)
            infos[name, label] = policy.forward(batch)[1]
    assert infos["still", "held"]["reconstruction"] == pytest.approx(infos["all", "held"]["reconstruction"])
    assert infos["all", "moving"]["reconstruction"] > 0
    assert infos["still", "moving"]["reconstruction"] == 0 and infos["still", "moving"]["flow_matching"] == 0
    with pytest.raises(ValueError, match="still_hand_targets_cm"):
        ahead_config(backbone_path, still_hand_targets_cm=-1.0)


def test_privileged_future_frames_replace_the_prediction_at_the_selection(backbone_path):
    """AheadPolicy.privileged_future_frames (policy_success.py --oracle-splice): the current frame as the
    "future" gives back the current grid exactly; another frame puts its tokens where the policy splices."""
    policy = AheadPolicy(ahead_config(backbone_path)).eval()
    obs = observation()
    tokens = policy.backbone.encode_patches(policy.backbone.preprocess_images(obs[IMAGE]))
    velocity = torch.zeros(2, 196, 2)
    velocity[:, 80:90] = 30.0  # a moving object: above tau_flow, so the selection is not empty
    policy.privileged_future_frames = lambda: obs[IMAGE]
    prediction = policy.model.predict(
        tokens, velocity, torch.zeros(2, 196, 2), policy.instruction(obs), fixed_horizon=1
    )
    assert prediction.selection.keep.any()
    same = policy.splice_privileged_future(tokens, prediction.selection, None)
    torch.testing.assert_close(same, tokens)
    other = observation(seed=5)[IMAGE]
    policy.privileged_future_frames = lambda: other
    future = policy.backbone.encode_patches(policy.backbone.preprocess_images(other))
    spliced = policy.splice_privileged_future(tokens, prediction.selection, None)
    index, keep = prediction.selection.index, prediction.selection.keep
    for b in range(2):
        chosen = index[b][keep[b]]
        torch.testing.assert_close(spliced[b, chosen], future[b, chosen])
        rest = torch.ones(196, dtype=torch.bool)
        rest[chosen] = False
        torch.testing.assert_close(spliced[b, rest], tokens[b, rest])
    policy.privileged_future_blend = 0.25  # a quarter of the way from the current tokens, only at the selection
    blended = policy.splice_privileged_future(tokens, prediction.selection, None)
    torch.testing.assert_close(blended, tokens + 0.25 * (spliced - tokens))
    policy.privileged_future_blend, policy.privileged_future_copy = 1.0, True  # the nearest current token instead
    copied = policy.splice_privileged_future(tokens, prediction.selection, None)
    for b in range(2):
        chosen = index[b][keep[b]]
        nearest = torch.cdist(future[b, chosen], tokens[b]).argmin(dim=-1)
        torch.testing.assert_close(copied[b, chosen], tokens[b, nearest])
        assert not torch.equal(copied[b, chosen], future[b, chosen])
    policy.privileged_future_copy, policy.privileged_future_latent = False, True  # the oracle's own latent decoded
    motion, horizon = (velocity, torch.zeros(2, 196, 2)), torch.full((2,), 3)
    decoded = policy.splice_privileged_future(tokens, prediction.selection, None, motion, horizon)
    reconstructed = policy.model.reconstruct_future(tokens, *motion, future, prediction.selection, horizon)
    for b in range(2):
        chosen = index[b][keep[b]]
        torch.testing.assert_close(decoded[b, chosen], reconstructed[b][keep[b]])
    with pytest.raises(ValueError, match="current motion and the horizon"):
        policy.splice_privileged_future(tokens, prediction.selection, None)
    policy.privileged_future_latent = False
    policy.privileged_future_frames = lambda: other[:1]
    with pytest.raises(AheadInputError, match="privileged future frames"):
        policy.splice_privileged_future(tokens, prediction.selection, None)


def test_missing_motion_or_tokens_name_the_command(policy):
    batch = training_batch()
    del batch[VELOCITY]
    with pytest.raises(AheadInputError, match="lerobot-ahead-enrich-motion"):
        policy.forward(batch)
    batch = training_batch()
    del batch[OBS_VLA_TOKENS]
    with pytest.raises(AheadInputError, match="lerobot-ahead-cache-tokens"):
        policy.forward(batch)
    batch = training_batch()
    batch[VELOCITY][0, 0, 0] = float("nan")
    with pytest.raises(AheadInputError, match="NaN"):
        policy.forward(batch)


def test_select_action_buffers_frames_and_reports_diagnostics(policy):
    policy.reset()
    obs = observation()
    for step in range(3):
        action = policy.select_action(obs)
        assert action.shape == (2, 5) and torch.isfinite(action).all()
        diag = policy.last_diagnostics
        assert diag.horizon.shape == (2,) and (diag.horizon >= 1).all() and (diag.horizon <= 10).all()
        assert diag.uncertainty.shape[0] == 2 and diag.saliency.shape == (2, 196)
        assert policy._motion.frames_seen == step + 1
        obs[IMAGE] = torch.roll(obs[IMAGE], 4, dims=-1)  # the scene moves 4 px per frame
    with pytest.raises(MotionBufferError, match="frame size changed"):
        policy.select_action({**obs, IMAGE: torch.rand(2, 3, 192, 192)})
    policy.reset()
    with pytest.raises(MotionBufferError, match="reset"):
        policy.select_action(observation(n=2))
        policy.select_action(observation(n=3))


def test_realized_horizon_follows_the_halting_rule(backbone_path):
    torch.manual_seed(0)
    policy = AheadPolicy(ahead_config(backbone_path, tau_u=1e-12))
    obs = observation()
    policy.reset()
    policy.select_action(obs)
    diag = policy.last_diagnostics
    assert torch.equal(diag.horizon, halting_horizon(diag.uncertainty, 1e-12, 10))
    assert diag.horizon.tolist() == [1, 1]  # any spread at all exceeds a tiny tau_u
    fixed = AheadPolicy(ahead_config(backbone_path, tau_u=1e-12, fixed_horizon=4))  # the paper's ablation
    fixed.reset()
    fixed.select_action(obs)
    assert fixed.last_diagnostics.horizon.tolist() == [4, 4]
    with pytest.raises(ValueError, match="fixed_horizon"):
        AheadConfig(fixed_horizon=0)


def test_execution_modes_query_when_they_should(backbone_path, monkeypatch):
    for mode, expected_queries in (("retarget", 10), ("chunked_replan", 2), ("open_loop", 1)):
        torch.manual_seed(0)  # the same world model: its ONNX rollout step is exported once
        policy = AheadPolicy(ahead_config(backbone_path, execution_mode=mode, n_action_steps=8))
        calls = []
        original = policy.predict_action_chunk
        monkeypatch.setattr(policy, "predict_action_chunk", lambda b, _o=original, _c=calls: _c.append(1) or _o(b))
        policy.reset()
        for _ in range(10):
            assert policy.select_action(observation()).shape == (2, 5)
        assert len(calls) == expected_queries, mode
        assert policy._motion.frames_seen == 10  # every frame reaches the motion buffer


@torch.no_grad()
def test_rollout_runtimes_agree_and_training_runs_torch(policy):
    """dynamics_runtime: ONNX Runtime and torch give the same rollout, halting included, from the same seed."""
    model = policy.model
    g = torch.Generator().manual_seed(0)
    z = torch.randn(3, model.config.latent_dim, generator=g)
    velocity, acceleration = 20 * torch.randn(3, 11, 2, generator=g), torch.randn(3, 11, 2, generator=g)
    selection = select_tokens(torch.rand(3, 196, generator=g), torch.rand(3, 196, generator=g) > 0.95, 11)
    model.config.dynamics_runtime = "torch"
    _, u, _ = model.rollout_latents(z, velocity, acceleration, selection, 10, None, torch.Generator().manual_seed(1))
    tau_u = float(u.median())  # halting at the median uncertainty: the horizons differ per sample
    results = {}
    for runtime in DYNAMICS_RUNTIMES:
        model.config.dynamics_runtime = runtime
        seed = torch.Generator().manual_seed(1)
        results[runtime] = model.rollout_latents(z, velocity, acceleration, selection, 10, tau_u, seed)
    model.config.dynamics_runtime = "onnxruntime"
    (means, u, horizon), (means_t, u_t, horizon_t) = results["onnxruntime"], results["torch"]
    assert torch.equal(horizon, horizon_t) and horizon.unique().numel() > 1
    assert torch.allclose(means, means_t, atol=1e-4) and torch.allclose(u, u_t, rtol=1e-3, atol=1e-6)
    assert not isinstance(model.rollout_step(), RolloutStep)
    with torch.enable_grad():
        assert isinstance(model.rollout_step(), RolloutStep)  # training never leaves torch


def test_eval_readies_the_rollout_before_the_first_action(backbone_path, monkeypatch):
    """eval() exports the ONNX rollout step, so a real-time loop's first action does not wait for it."""
    from lerobot_ahead.policies.ahead import onnx_runtime

    torch.manual_seed(7)  # weights no other test exported
    fresh = AheadPolicy(ahead_config(backbone_path)).eval()

    def no_export(*_):
        raise AssertionError("exported on the first action, not at eval()")

    monkeypatch.setattr(onnx_runtime, "export_rollout_step", no_export)
    fresh.reset()
    assert torch.isfinite(fresh.select_action(observation())).all()


def test_non_finite_prediction_falls_back_to_the_vla_action(policy, monkeypatch):
    policy.reset()
    obs = observation(seed=3)
    real_decode = policy.backbone.decode_actions
    calls = []

    def decode(tokens, instruction, state):
        calls.append(1)
        out = real_decode(tokens, instruction, state)
        return out * float("nan") if len(calls) == 1 else out

    monkeypatch.setattr(policy.backbone, "decode_actions", decode)
    action = policy.predict_action_chunk(obs)
    assert torch.isfinite(action).all() and policy.last_diagnostics.fallback
    tokens = policy.backbone.encode_patches(policy.backbone.preprocess_images(obs[IMAGE]))
    instruction = policy.backbone.encode_instruction([TASK] * 2)
    assert torch.equal(action, real_decode(tokens, instruction, obs[OBS_STATE]))


def test_kinematic_warp_predictor_decodes_the_warped_grid(backbone_path, monkeypatch):
    """--policy.predictor=kinematic_warp: the frozen decoder gets the whole grid warped by the measured motion
    over fixed_horizon steps (a token moving one patch a step lands 3 patches on), the horizon reported."""
    from lerobot_ahead.policies.ahead.kinematic_warp import flow_shift

    policy = AheadPolicy(ahead_config(backbone_path, predictor="kinematic_warp", fixed_horizon=3))
    velocity = torch.zeros(2, 196, 2)
    velocity[:, 20, 0] = 16.0 * 30  # one patch (16 px) per frame, to the right
    monkeypatch.setattr(policy._motion, "update", lambda images: (velocity, torch.zeros_like(velocity)))
    given = []
    decode = policy.backbone.decode_actions
    monkeypatch.setattr(policy.backbone, "decode_actions", lambda t, *a: given.append(t) or decode(t, *a))
    obs = observation(seed=3)
    policy.reset()
    policy.predict_action_chunk(obs)
    tokens = policy.backbone.encode_patches(policy.backbone.preprocess_images(obs[IMAGE]))
    assert torch.equal(given[0][:, 23], tokens[:, 20])  # landed 3 patches to the right
    assert torch.equal(given[0], flow_shift(tokens, velocity, torch.zeros_like(velocity), 3, 1 / 30, (14, 14), 16))
    assert policy.last_diagnostics.horizon.tolist() == [3, 3]
    with pytest.raises(ValueError, match="predictor"):
        AheadConfig(predictor="crystal_ball")


def test_save_and_reload_reproduce_actions(policy, tmp_path):
    policy.save_pretrained(tmp_path)
    reloaded = AheadPolicy.from_pretrained(str(tmp_path))
    obs = observation(seed=5)
    outs = []
    for p in (policy, reloaded):
        p.reset()
        torch.manual_seed(7)
        outs.append(p.predict_action_chunk(obs))
    assert torch.equal(outs[0], outs[1])


def test_bad_backbone_path_is_a_clear_error(tmp_path):
    with pytest.raises(BackboneError, match="backbone_path"):
        AheadPolicy(ahead_config(""))
    with pytest.raises(BackboneError):
        AheadPolicy(ahead_config(str(tmp_path / "missing")))


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="execution_mode"):
        AheadConfig(execution_mode="sometimes")
    with pytest.raises(ValueError, match="dynamics_runtime"):
        AheadConfig(dynamics_runtime="tensorrt")
    with pytest.raises(ValueError, match="n_samples"):
        AheadConfig(n_samples=1)
    assert AheadConfig(execution_mode="open_loop").n_action_steps == 8
    assert AheadConfig().observation_delta_indices == list(range(9))
    with pytest.raises(ValueError, match="rollout_stride"):
        AheadConfig(rollout_stride=0)


def test_rollout_stride_spaces_the_training_frames_and_the_kinematic_step():
    """--policy.rollout_stride=s: training frames t, t+s, ..., t+K_train*s and dt = s / fps per rollout step."""
    strided = AheadConfig(rollout_stride=3, k_train=4)
    assert strided.observation_delta_indices == [0, 3, 6, 9, 12]
    assert strided.dt == pytest.approx(3 / 30) and AheadConfig().dt == pytest.approx(1 / 30)


def test_a_relative_action_backbone_gets_absolute_targets(tmp_path):
    """The frozen VLA predicts action - state: AHEAD's postprocessor adds back the state its preprocessor saw."""
    from test_minivla import tiny_config

    from lerobot_ahead.policies.ahead.processor_ahead import make_ahead_pre_post_processors
    from lerobot_ahead.policies.minivla.modeling_minivla import MiniVLAPolicy
    from lerobot_ahead.policies.minivla.processor_minivla import make_minivla_pre_post_processors

    vla = tiny_config(use_relative_actions=True)
    vla.action_feature_names = ["target_x", "target_y", "target_z", "target_yaw", "gripper"]
    stats = {
        OBS_STATE: {"mean": torch.zeros(12), "std": torch.ones(12)},
        ACTION: {"mean": torch.zeros(5), "std": torch.ones(5)},
    }
    for part in (MiniVLAPolicy(vla), *make_minivla_pre_post_processors(vla, stats)):
        part.save_pretrained(tmp_path)
    pre, post = make_ahead_pre_post_processors(ahead_config(str(tmp_path)))
    state = torch.arange(12, dtype=torch.float32).unsqueeze(0)
    pre({OBS_STATE: state, "task": [TASK]})
    torch.testing.assert_close(post(torch.ones(1, 5)), torch.tensor([[1.0, 2.0, 3.0, 4.0, 1.0]]))
    training = training_batch()
    training[ACTION] = torch.randn(3, 5)  # a dataset action rides along in world-model batches: left untouched
    torch.testing.assert_close(pre(training)[ACTION], training[ACTION])


def test_difference_decoding_is_persistence_at_the_current_latent_and_trains(backbone_path):
    torch.manual_seed(0)
    difference = AheadPolicy(ahead_config(backbone_path, decoder_difference=True))
    model = difference.model
    current, index = torch.randn(2, 5, TOKEN_DIM), torch.randint(0, 196, (2, 5))
    z, z_later = torch.randn(2, 16), torch.randn(2, 16)
    torch.testing.assert_close(model.decode_tokens(z, z, current, index), current, rtol=0, atol=1e-6)
    moved = model.decode_tokens(z_later, z, current, index)
    expected = current + model.decoder(z_later, current, index) - model.decoder(z, current, index)
    torch.testing.assert_close(moved, expected)
    absolute = AheadPolicy(ahead_config(backbone_path))
    absolute.model.load_state_dict(model.state_dict())
    torch.testing.assert_close(
        absolute.model.decode_tokens(z_later, z, current, index), model.decoder(z_later, current, index)
    )
    difference.set_stage("world_model")
    loss, _ = difference.forward(training_batch())
    loss.backward()
    assert torch.isfinite(loss) and model.decoder.net[0].weight.grad.abs().sum() > 0
    assert model.encoder.input.weight.grad.abs().sum() > 0


def test_lerobot_train_fine_tune_overrides_leave_the_vla_statistics_and_raw_tokens(tmp_path):
    """lerobot-train --policy.path=<ahead checkpoint> writes the training dataset's statistics into LeRobot's
    standard (un)normalizer steps; AHEAD's state, action, tokens and motion must not change with them."""
    from lerobot.processor import PolicyProcessorPipeline
    from lerobot.processor.converters import policy_action_to_transition, transition_to_policy_action
    from test_minivla import tiny_config

    from lerobot_ahead.policies.ahead.processor_ahead import make_ahead_pre_post_processors
    from lerobot_ahead.policies.minivla.modeling_minivla import MiniVLAPolicy
    from lerobot_ahead.policies.minivla.processor_minivla import make_minivla_pre_post_processors

    vla_stats = {
        OBS_STATE: {"mean": torch.ones(12), "std": 2 * torch.ones(12)},
        ACTION: {"mean": 0.5 * torch.ones(5), "std": 3 * torch.ones(5)},
    }
    backbone = tmp_path / "vla"
    for part in (MiniVLAPolicy(tiny_config()), *make_minivla_pre_post_processors(tiny_config(), vla_stats)):
        part.save_pretrained(backbone)
    config = ahead_config(str(backbone))
    checkpoint = tmp_path / "ahead"
    for part in make_ahead_pre_post_processors(config):
        part.save_pretrained(checkpoint)
    dataset_stats = {  # what lerobot-train passes: the world-model dataset's numbers for every feature
        key: {"mean": torch.full(feature.shape, 7.0), "std": torch.full(feature.shape, 5.0)}
        for key, feature in {**config.input_features, **config.output_features}.items()
    }
    features = {**config.input_features, **config.output_features}
    pre = PolicyProcessorPipeline.from_pretrained(
        checkpoint,
        config_filename="policy_preprocessor.json",
        overrides={
            "normalizer_processor": {
                "stats": dataset_stats, "features": features, "norm_map": config.normalization_mapping
            }
        },
    )  # fmt: skip
    post = PolicyProcessorPipeline.from_pretrained(
        checkpoint,
        config_filename="policy_postprocessor.json",
        overrides={
            "unnormalizer_processor": {
                "stats": dataset_stats, "features": config.output_features, "norm_map": config.normalization_mapping
            }
        },
        to_transition=policy_action_to_transition,
        to_output=transition_to_policy_action,
    )  # fmt: skip
    batch = training_batch(b=2, t=1)
    out = pre(dict(batch))
    torch.testing.assert_close(out[OBS_STATE], (batch[OBS_STATE] - 1) / 2)
    torch.testing.assert_close(out[OBS_VLA_TOKENS], batch[OBS_VLA_TOKENS])
    torch.testing.assert_close(out[VELOCITY], batch[VELOCITY])
    torch.testing.assert_close(post(torch.ones(2, 5)), torch.full((2, 5), 3.5))


def test_future_aim_alignment_target_is_the_aim_at_t_plus_k_relative_to_now(tmp_path):
    """For a relative-action VLA: pi(v_{t+k}, s_{t+k}) + (s_{t+k} - s_t) std_s / std_a on the relative dims."""
    from test_minivla import tiny_config

    from lerobot_ahead.policies.minivla.modeling_minivla import MiniVLAPolicy
    from lerobot_ahead.policies.minivla.processor_minivla import make_minivla_pre_post_processors

    vla = tiny_config(use_relative_actions=True)
    vla.action_feature_names = ["target_x", "target_y", "target_z", "target_yaw", "gripper"]
    stats = {
        OBS_STATE: {"mean": torch.zeros(12), "std": 2 * torch.ones(12)},
        ACTION: {"mean": torch.zeros(5), "std": 0.5 * torch.ones(5)},
    }
    torch.manual_seed(0)
    for part in (MiniVLAPolicy(vla), *make_minivla_pre_post_processors(vla, stats)):
        part.save_pretrained(tmp_path)
    policy = AheadPolicy(ahead_config(str(tmp_path), alignment_target="future_aim", stage="alignment"))
    batch = training_batch()
    tokens = batch[OBS_VLA_TOKENS].view(3, 4, 196, TOKEN_DIM)
    instruction = policy.backbone.encode_instruction([TASK] * 3)
    now, future = batch[OBS_STATE][:, 0], batch[OBS_STATE][:, 2]
    target = policy.alignment_target_actions(tokens[:, 2], instruction, now, future)
    plain = policy.backbone.decode_actions(tokens[:, 2], instruction, future)
    shift = torch.zeros(3, 5)
    shift[:, :4] = (future[:, :4] - now[:, :4]) * 2 / 0.5  # the gripper is excluded from relative actions
    torch.testing.assert_close(target, plain + shift[:, None])
    policy.config.alignment_target = "current_state"
    torch.testing.assert_close(
        policy.alignment_target_actions(tokens[:, 2], instruction, now, future),
        policy.backbone.decode_actions(tokens[:, 2], instruction, now),
    )
    policy.config.alignment_target = "future_aim"
    loss, _ = policy.forward(batch)
    loss.backward()
    assert torch.isfinite(loss) and policy.model.alignment.net[0].weight.grad is not None
    with pytest.raises(ValueError, match="alignment_target='tomorrow'"):
        ahead_config(str(tmp_path), alignment_target="tomorrow")


def test_previous_latent_source_rolls_out_persistence_when_the_field_is_zero_and_trains(backbone_path):
    """``flow_source=previous_latent`` end to end: with a zero field (and no source noise) every rollout step, in
    either runtime, returns the encoder's latent, so the spliced grid with difference decoding is the current one."""
    torch.manual_seed(11)  # weights no other test exported
    config = ahead_config(backbone_path, flow_source="previous_latent", flow_source_noise=0.0, decoder_difference=True)
    model = AheadPolicy(config).model.eval()
    torch.nn.init.zeros_(model.dynamics.output[-1].weight)
    torch.nn.init.zeros_(model.dynamics.output[-1].bias)
    g = torch.Generator().manual_seed(0)
    z = torch.randn(2, model.config.latent_dim, generator=g)
    velocity, acceleration = 20 * torch.randn(2, 9, 2, generator=g), torch.randn(2, 9, 2, generator=g)
    selection = select_tokens(torch.rand(2, 196, generator=g), torch.rand(2, 196, generator=g) > 0.95, 9)
    for runtime in DYNAMICS_RUNTIMES:
        model.config.dynamics_runtime = runtime
        with torch.no_grad():
            means, u, _ = model.rollout_latents(z, velocity, acceleration, selection, 4, None, g)
        torch.testing.assert_close(means, z[:, None].expand(-1, 4, -1), rtol=0, atol=1e-5)
        assert u.abs().max() < 1e-8
    policy = AheadPolicy(ahead_config(backbone_path, flow_source="previous_latent"))
    policy.set_stage("world_model")
    loss, _ = policy.forward(training_batch())
    loss.backward()
    assert torch.isfinite(loss) and policy.model.dynamics.output[-1].weight.grad.abs().sum() > 0
    assert policy.model.encoder.input.weight.grad.abs().sum() > 0
    with pytest.raises(ValueError, match="flow_source"):
        ahead_config(backbone_path, flow_source="data")


def test_own_sample_conditioning_feeds_the_model_its_own_chain(backbone_path, monkeypatch):
    """``rollout_conditioning=own_samples``: step k+1's loss is conditioned on the sampled chain, not the target."""
    torch.manual_seed(3)
    policy = AheadPolicy(ahead_config(backbone_path, flow_source="previous_latent", rollout_conditioning="own_samples"))
    policy.set_stage("world_model")
    dynamics, seen = policy.model.dynamics, []
    integrated = []
    real_loss, real_integrate = dynamics.loss, dynamics.integrate
    monkeypatch.setattr(
        dynamics, "loss", lambda target, previous, c: (seen.append(previous), real_loss(target, previous, c))[1]
    )
    monkeypatch.setattr(dynamics, "integrate", lambda *a: (integrated.append(real_integrate(*a)), integrated[-1])[1])
    loss, _ = policy.forward(training_batch())
    loss.backward()
    k_train = policy.config.k_train
    assert len(seen) == k_train and len(integrated) == k_train
    assert seen[0].requires_grad  # z_t itself, with gradient into the encoder
    for previous, chain in zip(seen[1:], integrated, strict=False):
        assert torch.equal(previous, chain) and not previous.requires_grad
    assert torch.isfinite(loss) and policy.model.encoder.input.weight.grad.abs().sum() > 0


def test_hand_tokens_kept_current_are_the_patches_around_the_projected_tcp(backbone_path):
    """keep_hand_tokens_radius: the backbone places the TCP (state, unnormalized) through its camera; the
    spliced grid keeps the current tokens there, and a backbone without a camera says which flag to unset."""
    from test_minivla import _camera_readout_policy

    from lerobot_ahead.backbones.interface import BackboneReference
    from lerobot_ahead.backbones.minivla_adapter import MiniVLABackbone

    camera_vla = MiniVLABackbone(_camera_readout_policy(), BackboneReference("minivla", "in-memory", None))
    head = camera_vla.policy.model.object_head
    tcp = torch.tensor([[0.45, -0.05, 0.11], [0.30, 0.10, 0.25]])
    state = torch.zeros(2, 12)
    state[:, :3] = (tcp - head.tcp_mean) / head.tcp_std
    near = camera_vla.robot_patches(state, 1)
    cols = camera_vla.grid.cols
    for b, (row, col) in enumerate(head.camera(tcp).round().long().tolist()):
        expected = {
            (r, c) for r in range(row - 1, row + 2) for c in range(col - 1, col + 2) if 0 <= r < 14 and 0 <= c < 14
        }
        assert {(int(i) // cols, int(i) % cols) for i in near[b].nonzero().flatten()} == expected
    policy = AheadPolicy(ahead_config(backbone_path, keep_hand_tokens_radius=1))
    with pytest.raises(BackboneError, match="keep_hand_tokens_radius=null"):
        policy.backbone.robot_patches(state, 1)
    # the world model's splice: kept-current positions hold the observed tokens even where selected
    model = policy.model.eval()
    g = torch.Generator().manual_seed(0)
    tokens = torch.randn(2, 196, TOKEN_DIM, generator=g)
    velocity, acceleration = 30 * torch.randn(2, 196, 2, generator=g), torch.randn(2, 196, 2, generator=g)
    instruction = policy.backbone.encode_instruction(["pick up the red cup"] * 2)
    torch.nn.init.normal_(model.alignment.net[-1].weight)  # so that a spliced token visibly differs
    full = model.predict(tokens, velocity, acceleration, instruction, torch.Generator().manual_seed(1))
    replaced = torch.zeros(2, 196, dtype=torch.bool).scatter(1, full.selection.index, full.selection.keep)
    keep_current = replaced & (torch.rand(2, 196, generator=g) < 0.5)
    kept = model.predict(
        tokens, velocity, acceleration, instruction, torch.Generator().manual_seed(1), None, keep_current
    )
    assert keep_current.any() and (replaced & ~keep_current).any()
    assert torch.equal(kept.tokens[keep_current], tokens[keep_current])
    assert torch.equal(kept.tokens[~keep_current], full.tokens[~keep_current])
    assert not torch.equal(full.tokens[keep_current], tokens[keep_current])
    with pytest.raises(ValueError, match="keep_hand_tokens_radius"):
        ahead_config(backbone_path, keep_hand_tokens_radius=-1)


def test_a_dataset_cached_with_another_cut_of_the_backbone_is_refused(backbone_path, tmp_path):
    """The same weights cut after the stem (minivla_stem) give other tokens: the adapter must match too."""
    import json
    from types import SimpleNamespace

    from lerobot_ahead.datasets.token_cache import TOKEN_CACHE_INFO_FILE, TokenCacheInfo, backbone_fingerprint
    from lerobot_ahead.policies.ahead.modeling_ahead import check_training_dataset, load_backbone

    config = ahead_config(backbone_path)
    backbone = load_backbone(config)
    meta = SimpleNamespace(features=token_dataset_features(), root=tmp_path, repo_id="local/cached")
    for adapter in ("minivla", "minivla_stem"):
        info = TokenCacheInfo(
            OBS_VLA_TOKENS, adapter, backbone_path, None, backbone_fingerprint(backbone_path), 14, 14, 16,
            (224, 224), TOKEN_DIM, IMAGE, "local/source", None,
        )  # fmt: skip
        (tmp_path / TOKEN_CACHE_INFO_FILE).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / TOKEN_CACHE_INFO_FILE).write_text(json.dumps(info.to_json()))
        if adapter == "minivla":
            check_training_dataset(config, meta, backbone)  # the cut the policy uses: accepted
        else:
            with pytest.raises(AheadInputError, match=r"'minivla_stem' cut.*--backbone\.adapter=minivla"):
                check_training_dataset(config, meta, backbone)


def test_a_dataset_whose_motion_another_estimator_made_is_refused(backbone_path, tmp_path):
    """meta/motion_features.json (lerobot-ahead-enrich-motion; kept by the token cache, else read from the cache's
    source) names the flow estimator: training with another --policy.motion_estimator is refused."""
    import json
    from types import SimpleNamespace

    from lerobot_ahead.datasets.motion_features import MOTION_METADATA_FILE
    from lerobot_ahead.datasets.token_cache import TOKEN_CACHE_INFO_FILE, TokenCacheInfo, backbone_fingerprint
    from lerobot_ahead.policies.ahead.modeling_ahead import check_training_dataset, load_backbone

    source, cached = tmp_path / "motion", tmp_path / "tokens"
    (source / "meta").mkdir(parents=True)
    (cached / "meta").mkdir(parents=True)
    (source / MOTION_METADATA_FILE).write_text(json.dumps({"estimator": {"name": "farneback", "params": {}}}))
    info = TokenCacheInfo(
        OBS_VLA_TOKENS, "minivla", backbone_path, None, backbone_fingerprint(backbone_path), 14, 14, 16,
        (224, 224), TOKEN_DIM, IMAGE, "local/motion", str(source),
    )  # fmt: skip
    (cached / TOKEN_CACHE_INFO_FILE).write_text(json.dumps(info.to_json()))
    meta = SimpleNamespace(features=token_dataset_features(), root=cached, repo_id="local/tokens")
    dis = ahead_config(backbone_path)  # the default estimator, dis
    backbone = load_backbone(dis)
    with pytest.raises(AheadInputError, match=r"'farneback' flow estimator.*--policy\.motion_estimator=farneback"):
        check_training_dataset(dis, meta, backbone)  # found through the cache's source
    check_training_dataset(ahead_config(backbone_path, motion_estimator="farneback"), meta, backbone)
    (cached / MOTION_METADATA_FILE).write_text(json.dumps({"estimator": {"name": "dis", "params": {}}}))
    check_training_dataset(dis, meta, backbone)  # the cache's own copy comes first
    (cached / MOTION_METADATA_FILE).write_text("{}")
    with pytest.raises(AheadInputError, match="does not name its estimator"):
        check_training_dataset(dis, meta, backbone)


def test_warp_proposal_hands_the_decoder_what_the_motion_carries_to_each_token_and_trains(backbone_path):
    """decoder_warp_proposal: the proposal at k is the current grid forward-splatted by the measured motion over
    k rollout steps (kinematic_warp.flow_shift) and each token's own displacement; the decoder reads it (another
    proposal, another output), the decoding at z_t reads horizon 0, so with nothing moving and z_{t+k} = z_t the
    difference decoding is persistence; the world-model losses train through it and predict runs."""
    torch.manual_seed(0)
    policy = AheadPolicy(ahead_config(backbone_path, decoder_warp_proposal=True, decoder_difference=True))
    model = policy.model
    tokens = torch.randn(2, 196, TOKEN_DIM)
    velocity, acceleration = torch.zeros(2, 196, 2), torch.zeros(2, 196, 2)
    velocity[:, 3 * 14 + 3, 0] = 16.0 / model.config.dt  # one patch to the right per rollout step
    index = torch.tensor([[3 * 14 + 5, 3 * 14 + 3, 0]] * 2)
    warp = model.warp_proposal(tokens, velocity, acceleration, 2, index)
    assert torch.equal(warp.tokens[:, 0], tokens[:, 3 * 14 + 3])  # the mover lands two patches on
    assert torch.equal(warp.tokens[:, 2], tokens[:, 0])  # nothing moves there
    assert warp.displacement[:, 1].tolist() == [[2.0, 0.0]] * 2 and warp.displacement[:, 0].abs().sum() == 0
    per_sample = model.warp_proposal(tokens, velocity, acceleration, torch.tensor([2, 1]), index)
    assert per_sample.displacement[:, 1, 0].tolist() == [2.0, 1.0]
    z, z_later = torch.randn(2, 16), torch.randn(2, 16)
    current = gather(tokens, index)
    still = model.warp_proposal(tokens, torch.zeros_like(velocity), acceleration, 2, index)
    torch.testing.assert_close(model.decode_tokens(z, z, current, index, still), current, rtol=0, atol=1e-6)
    assert not torch.allclose(model.decode_tokens(z_later, z, current, index, warp), model.decode_tokens(
        z_later, z, current, index, still))  # fmt: skip
    with pytest.raises(ValueError, match="decoder_warp_proposal"):
        model.decoder(z, current, index)
    policy.set_stage("world_model")
    loss, _ = policy.forward(training_batch())
    loss.backward()
    assert torch.isfinite(loss) and model.decoder.proposal_norm.weight.grad.abs().sum() > 0
    policy.eval()
    policy.reset()
    assert torch.isfinite(policy.select_action(observation())).all()


def gather(values: torch.Tensor, index: torch.Tensor) -> torch.Tensor:
    return values.gather(1, index[..., None].expand(-1, -1, values.shape[-1]))
