"""The policy processor pipelines of this package's policies, with LeRobot's relative-action pair.

One layout for `minivla` and `ahead` (paper Section 3: AHEAD decodes through the frozen VLA, so it must
turn the decoded chunk into the same absolute targets the VLA's own postprocessor would): rename ->
batch -> [relative] -> device -> normalize, and unnormalize -> [absolute] -> cpu, in OpenPI's order
as pi0.5's processor has it.
"""

from typing import Any

from lerobot.processor import (
    AbsoluteActionsProcessorStep,
    PolicyAction,
    PolicyProcessorPipeline,
    RelativeActionsProcessorStep,
    make_policy_processor_pipelines,
)
from lerobot.processor.factory import DefaultPolicyProcessorSteps


def pipelines_with_relative_actions(
    steps: DefaultPolicyProcessorSteps, relative: RelativeActionsProcessorStep | None, absolute: bool
) -> tuple[
    PolicyProcessorPipeline[dict[str, Any], dict[str, Any]],
    PolicyProcessorPipeline[PolicyAction, PolicyAction],
]:
    """LeRobot's default steps plus ``relative`` (None: neither relative nor absolute step) and an absolute
    step reading its cached state, enabled when ``absolute``."""
    extra_in = [relative] if relative is not None else []
    extra_out = [AbsoluteActionsProcessorStep(enabled=absolute, relative_step=relative)] if relative is not None else []
    return make_policy_processor_pipelines(
        input_steps=[steps.rename_observations, steps.add_batch_dim, *extra_in, steps.to_device, steps.normalize],
        output_steps=[steps.unnormalize, *extra_out, steps.to_cpu],
    )
