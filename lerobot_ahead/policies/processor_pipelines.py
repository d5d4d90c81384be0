"""The policy processor pipelines of this package's policies, with LeRobot's relative-action pair.

One layout for `minivla` and `ahead` (paper Section 3: AHEAD decodes through the frozen VLA, so it must
turn the decoded chunk into the same absolute targets the VLA's own postprocessor would): rename ->
batch -> [relative] -> device -> normalize, and unnormalize -> [absolute] -> cpu, in OpenPI's order
as pi0.5's processor has it. An optional last output step snaps the gripper command to the levels the
demonstrations use (``GripperLevelsProcessorStep``).
"""

from dataclasses import dataclass, field
from typing import Any

import torch
from lerobot.configs.types import PipelineFeatureType, PolicyFeature
from lerobot.lerobot_types import EnvTransition, TransitionKey
from lerobot.processor import (
    AbsoluteActionsProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    ProcessorStep,
    ProcessorStepRegistry,
    RelativeActionsProcessorStep,
    make_policy_processor_pipelines,
)
from lerobot.processor.factory import DefaultPolicyProcessorSteps


def check_gripper_levels(levels: list[float], flag: str) -> None:
    """At least two levels in increasing order, or a ValueError naming ``flag`` (the option that gave them)."""
    if len(levels) < 2 or sorted(levels) != list(levels):
        raise ValueError(
            f"{flag}={levels}: give at least two levels in increasing order (e.g. [0,0.2,1]), or leave it unset"
        )


@ProcessorStepRegistry.register("gripper_levels_processor")
@dataclass
class GripperLevelsProcessorStep(ProcessorStep):
    """Snaps the gripper dimension of the (absolute) action to the nearest of ``levels``.

    Why: an L1-regressed gripper command between the demonstrations' levels (the pick expert commands open 0,
    pre-close 0.2, closed 1) half-closes the fingers while the hand is still descending, and the cup is then
    grasped by its rim (traced, docs/minivla.md); OpenVLA-OFT binarizes its gripper output the same way.
    """

    index: int = -1
    levels: list[float] = field(default_factory=lambda: [0.0, 1.0])

    def __post_init__(self) -> None:
        check_gripper_levels(self.levels, "gripper_levels")

    def __call__(self, transition: EnvTransition) -> EnvTransition:
        action = transition.get(TransitionKey.ACTION)
        if action is None:
            return transition
        levels = torch.as_tensor(self.levels, dtype=action.dtype, device=action.device)
        snapped = action.clone()
        nearest = (action[..., self.index, None] - levels).abs().argmin(dim=-1)
        snapped[..., self.index] = levels[nearest]
        new_transition = transition.copy()
        new_transition[TransitionKey.ACTION] = snapped
        return new_transition

    def get_config(self) -> dict[str, Any]:
        return {"index": self.index, "levels": list(self.levels)}

    def transform_features(
        self, features: dict[PipelineFeatureType, dict[str, PolicyFeature]]
    ) -> dict[PipelineFeatureType, dict[str, PolicyFeature]]:
        return features


def gripper_index(action_names: list[str] | None, action_dim: int, name: str = "gripper") -> int:
    """The action dimension named ``name`` (the sim's and xArm's actions end with it when unnamed)."""
    if action_names is None:
        return action_dim - 1
    if name not in action_names:
        raise ValueError(
            f"--policy.gripper_levels snaps the action named {name!r}, but the dataset's actions are {action_names}: "
            "leave --policy.gripper_levels unset for actions without a gripper"
        )
    return action_names.index(name)


def pipelines_with_relative_actions(
    steps: DefaultPolicyProcessorSteps,
    relative: RelativeActionsProcessorStep | None,
    absolute: bool,
    gripper: GripperLevelsProcessorStep | None = None,
    after_normalize: ProcessorStep | None = None,
    after_unnormalize: ProcessorStep | None = None,
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """LeRobot's default steps plus ``relative`` (None: neither relative nor absolute step) and an absolute
    step reading its cached state, enabled when ``absolute``; ``gripper`` snaps the absolute gripper command.
    ``after_normalize`` / ``after_unnormalize``: a step right after LeRobot's (un)normalizer (AHEAD's
    normalization with the frozen VLA's statistics, processor_ahead.py)."""
    extra_in = [relative] if relative is not None else []
    extra_out = [AbsoluteActionsProcessorStep(enabled=absolute, relative_step=relative)] if relative is not None else []
    normalized = [after_normalize] if after_normalize is not None else []
    unnormalized = [after_unnormalize] if after_unnormalize is not None else []
    snap = [gripper] if gripper is not None else []
    front = [steps.rename_observations, steps.add_batch_dim, *extra_in, steps.to_device, steps.normalize]
    return make_policy_processor_pipelines(
        input_steps=[*front, *normalized],
        output_steps=[steps.unnormalize, *unnormalized, *extra_out, *snap, steps.to_cpu],
    )
