"""`--policy.type=minivla`: the embedded OpenVLA-shaped VLA that AHEAD wraps by default."""

from lerobot_ahead.policies.minivla.configuration_minivla import MiniVLAConfig

__all__ = ["MiniVLAConfig"]
