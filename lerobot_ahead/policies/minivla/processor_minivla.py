"""Pre/post-processing of `minivla`: LeRobot's default pipeline (state/action mean-std
normalization, batching, device placement); images are normalized inside the model.

With ``use_relative_actions`` the pipeline also holds LeRobot's relative/absolute action pair, in
OpenPI's order (as pi0.5's processor does): raw -> relative -> normalize -> model -> unnormalize ->
absolute. The postprocessor adds back the state the preprocessor last saw, so a policy queried every
step (``n_action_steps=1``, the paper's closed-loop "Retargeting VLA") always executes absolute targets.
With ``gripper_levels`` the postprocessor then snaps the gripper command to the nearest level.
"""

from typing import Any

import torch
from lerobot.processor import (
    PolicyAction,
    PolicyProcessorPipeline,
    RelativeActionsProcessorStep,
    make_default_policy_processor_steps,
)

from lerobot_ahead.policies.minivla.configuration_minivla import MiniVLAConfig
from lerobot_ahead.policies.processor_pipelines import (
    GripperLevelsProcessorStep,
    gripper_index,
    pipelines_with_relative_actions,
)


def make_minivla_pre_post_processors(
    config: MiniVLAConfig,
    dataset_stats: dict[str, dict[str, torch.Tensor]] | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    steps = make_default_policy_processor_steps(config, dataset_stats, normalizer_device=config.device)
    relative = RelativeActionsProcessorStep(
        enabled=config.use_relative_actions,
        exclude_joints=list(config.relative_exclude_joints),
        action_names=config.action_feature_names,
    )
    gripper = None
    if config.gripper_levels is not None:
        index = gripper_index(config.action_feature_names, config.action_feature.shape[0])
        gripper = GripperLevelsProcessorStep(index=index, levels=list(config.gripper_levels))
    return pipelines_with_relative_actions(steps, relative, absolute=config.use_relative_actions, gripper=gripper)
