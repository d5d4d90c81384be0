"""Pre/post-processing of `ahead`: LeRobot's default pipeline with the frozen VLA's own statistics.

Paper: Section 3 (AHEAD never changes the VLA): the frozen action decoder was trained on state and
action normalized with *its* dataset's statistics, so AHEAD normalizes ``observation.state`` and
unnormalizes ``action`` with exactly those (read from the backbone checkpoint's saved preprocessor),
whatever dataset the world model is trained on. VLA tokens and motion features are not normalized:
the world model works in the VLA's raw feature space (Section 4.2), motion is scaled inside the model.
A VLA trained on relative actions (``use_relative_actions``) gets LeRobot's absolute-action step
here too, with the VLA's settings, so the decoded chunk becomes absolute targets (decoded action +
current state) as the VLA's own postprocessor would.

The VLA's statistics live in steps of their own, ``ahead_vla_normalizer`` and ``ahead_vla_unnormalizer``
(:class:`VLANormalizerProcessorStep`, :class:`VLAUnnormalizerProcessorStep`). LeRobot's standard
``normalizer_processor`` / ``unnormalizer_processor`` steps stay in the pipelines as identities (the
config's ``normalization_mapping`` is IDENTITY throughout): ``lerobot-train --policy.path=<checkpoint>``
(the alignment stage, any fine-tuning) overwrites those two steps' statistics with the training
dataset's and their mapping with the config's, which for AHEAD would normalize the cached tokens and
motion and the VLA's state with the world-model dataset's numbers. Measured before this split: an
alignment run from the world-model checkpoint saved the conveyor dataset's absolute-action statistics
for a relative-action VLA, and its targets landed 0.5-1.7 m from the hand.
"""

from dataclasses import dataclass
from typing import Any

import torch
from lerobot.configs.types import FeatureType, NormalizationMode, PolicyFeature
from lerobot.processor import (
    NormalizerProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStepRegistry,
    RelativeActionsProcessorStep,
    UnnormalizerProcessorStep,
    make_default_policy_processor_steps,
)
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_ahead.backbones.interface import BackboneError
from lerobot_ahead.policies.ahead.configuration_ahead import AheadConfig
from lerobot_ahead.policies.processor_pipelines import pipelines_with_relative_actions

VLA_NORM_MAP = {FeatureType.STATE: NormalizationMode.MEAN_STD, FeatureType.ACTION: NormalizationMode.MEAN_STD}


@dataclass
@ProcessorStepRegistry.register(name="ahead_vla_normalizer")
class VLANormalizerProcessorStep(NormalizerProcessorStep):
    """``observation.state`` normalized with the frozen VLA's statistics (module docstring)."""


@dataclass
@ProcessorStepRegistry.register(name="ahead_vla_unnormalizer")
class VLAUnnormalizerProcessorStep(UnnormalizerProcessorStep):
    """``action`` unnormalized with the frozen VLA's statistics (module docstring)."""


def backbone_preprocessor(config: AheadConfig) -> PolicyProcessorPipeline:
    try:
        pipeline = PolicyProcessorPipeline.from_pretrained(
            config.backbone_path, config_filename="policy_preprocessor.json", revision=config.backbone_revision
        )
    except Exception as err:
        raise BackboneError(
            f"cannot read the frozen VLA's preprocessor from {config.backbone_path!r} ({err}); point "
            "--policy.backbone_path at a checkpoint folder written by lerobot-train (it holds policy_preprocessor.json)"
        ) from err
    return pipeline


def backbone_statistics(config: AheadConfig, pipeline: PolicyProcessorPipeline) -> dict[str, dict[str, torch.Tensor]]:
    """``observation.state`` and ``action`` statistics of the frozen VLA (from its saved preprocessor)."""
    for step in pipeline.steps:
        if isinstance(step, NormalizerProcessorStep):
            stats = {k: v for k, v in step.stats.items() if k in (OBS_STATE, ACTION)}
            if OBS_STATE in stats and ACTION in stats:
                return stats
    raise BackboneError(f"the preprocessor of {config.backbone_path!r} has no state/action statistics")


def make_ahead_pre_post_processors(
    config: AheadConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
    **kwargs: Any,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    del dataset_stats  # the frozen VLA's statistics, never the world-model dataset's (module docstring)
    backbone = backbone_preprocessor(config)  # read once: statistics and relative-action settings
    stats = backbone_statistics(config, backbone)
    # LeRobot's standard steps, identities (normalization_mapping is IDENTITY), for lerobot-train to override
    steps = make_default_policy_processor_steps(config, None, normalizer_device=config.device)
    state = config.input_features.get(
        OBS_STATE, PolicyFeature(FeatureType.STATE, tuple(stats[OBS_STATE]["mean"].shape))
    )
    action = config.output_features[ACTION]
    vla_in = VLANormalizerProcessorStep(
        features={OBS_STATE: state}, norm_map=VLA_NORM_MAP, stats={OBS_STATE: stats[OBS_STATE]}, device=config.device
    )
    vla_out = VLAUnnormalizerProcessorStep(
        features={ACTION: action}, norm_map=VLA_NORM_MAP, stats={ACTION: stats[ACTION]}
    )
    backbone_relative = backbone_relative_actions(backbone)
    relative = None
    if backbone_relative is not None:
        # Disabled: it only remembers the state it saw (AHEAD's training batches hold no action chunk for the VLA;
        # its losses are in token space), and the absolute step adds that state to the decoded relative action.
        relative = RelativeActionsProcessorStep(**(backbone_relative.get_config() | {"enabled": False}))
    return pipelines_with_relative_actions(
        steps, relative, absolute=True, after_normalize=vla_in, after_unnormalize=vla_out
    )


def backbone_relative_actions(pipeline: PolicyProcessorPipeline) -> RelativeActionsProcessorStep | None:
    """The frozen VLA's enabled relative-action step in its preprocessor (None: it predicts absolute actions)."""
    for step in pipeline.steps:
        if isinstance(step, RelativeActionsProcessorStep) and step.enabled:
            return step
    return None
