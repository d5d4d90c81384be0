"""`--policy.type=ahead`: AHEAD's motion-aware latent world model around a frozen VLA (paper Section 4)."""

from lerobot_ahead.policies.ahead import processor_ahead  # noqa: F401  (registers the ahead_vla_* steps)
from lerobot_ahead.policies.ahead.configuration_ahead import AheadConfig

__all__ = ["AheadConfig"]
