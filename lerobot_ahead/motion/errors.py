"""Exceptions raised by the motion package (one root, one subclass per failure kind).

Every message names what failed and how to fix it: the estimator and frame for a non-finite flow
field, the valid names for an unknown estimator, the file and the download address for missing RAFT
weights. Subclasses also derive from the matching built-in (``ValueError``, ``RuntimeError``) so
callers that only know the built-ins still catch them.
"""

from __future__ import annotations


class MotionError(Exception):
    """Root of every error raised by :mod:`lerobot_ahead.motion`."""


class UnknownFlowEstimatorError(MotionError, ValueError):
    """``make_flow_estimator`` got a name that is not registered; the message lists the valid ones."""


class InvalidFrameError(MotionError, ValueError):
    """A frame is not a uint8 ``(H, W, 3)`` RGB image, or the two frames of a pair differ in shape."""


class PatchGridError(MotionError, ValueError):
    """A flow field or image does not tile into whole ``patch_size x patch_size`` patches."""


class NonFiniteFlowError(MotionError, ValueError):
    """An estimator returned NaN or inf; raised instead of letting it reach the world model."""


class RaftWeightsError(MotionError, RuntimeError):
    """RAFT weights are neither in a given file, nor in torchvision's cache, nor downloadable."""


class InvalidParameterError(MotionError, ValueError):
    """An estimator or pipeline parameter is out of range; the message quotes the value."""
