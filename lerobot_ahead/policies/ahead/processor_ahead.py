"""Pre/post-processing of `ahead`: LeRobot's default pipeline with the frozen VLA's own statistics.

Paper: Section 3 (AHEAD never changes the VLA): the frozen action decoder was trained on state and
action normalized with *its* dataset's statistics, so AHEAD normalizes ``observation.state`` and
unnormalizes ``action`` with exactly those (read from the backbone checkpoint's saved preprocessor),
whatever dataset the world model is trained on. VLA tokens and motion features are not normalized:
the world model works in the VLA's raw feature space (Section 4.2), motion is scaled inside the model.
A VLA trained on relative actions (``use_relative_actions``) gets LeRobot's absolute-action step
here too, with the VLA's settings, so the decoded chunk becomes absolute targets (decoded action +
current state) as the VLA's own postprocessor would.
"""

from typing import Any

import torch
from lerobot.configs.types import FeatureType
from lerobot.processor import (
    NormalizerProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    RelativeActionsProcessorStep,
    make_default_policy_processor_steps,
)
from lerobot.utils.constants import ACTION, OBS_STATE

from lerobot_ahead.backbones.interface import BackboneError
from lerobot_ahead.policies.ahead.configuration_ahead import AheadConfig
from lerobot_ahead.policies.processor_pipelines import pipelines_with_relative_actions


def _backbone_preprocessor(config: AheadConfig) -> PolicyProcessorPipeline:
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
    backbone = _backbone_preprocessor(config)  # read once: statistics and relative-action settings
    stats = backbone_statistics(config, backbone)
    for key, feature in config.input_features.items():
        if feature.type is FeatureType.STATE and key != OBS_STATE:
            stats.pop(key, None)  # tokens and motion stay raw
    steps = make_default_policy_processor_steps(config, stats, normalizer_device=config.device)
    backbone_relative = backbone_relative_actions(backbone)
    relative = None
    if backbone_relative is not None:
        # Disabled: it only remembers the state it saw (AHEAD's training batches hold no action chunk for the VLA;
        # its losses are in token space), and the absolute step adds that state to the decoded relative action.
        relative = RelativeActionsProcessorStep(**(backbone_relative.get_config() | {"enabled": False}))
    return pipelines_with_relative_actions(steps, relative, absolute=True)


def backbone_relative_actions(pipeline: PolicyProcessorPipeline) -> RelativeActionsProcessorStep | None:
    """The frozen VLA's enabled relative-action step in its preprocessor (None: it predicts absolute actions)."""
    for step in pipeline.steps:
        if isinstance(step, RelativeActionsProcessorStep) and step.enabled:
            return step
    return None
