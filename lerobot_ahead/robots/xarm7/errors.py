"""Exceptions of the xArm 7 driver and teleoperators: one root, a subclass per way to fail."""

from lerobot.utils.errors import DeviceNotConnectedError


class XArm7Error(RuntimeError):
    """Root of every error the xArm 7 driver raises on purpose."""


class XArmFaultError(XArm7Error):
    """The controller reported an error or warning, or refused a command; motion was stopped.

    The message names the code and its meaning from UFACTORY's tables. The driver latches the
    fault: every later command raises it again until `XArm7.clear_fault()` succeeds.
    """

    def __init__(self, message: str, code: int | None = None):
        super().__init__(message)
        self.code = code


class XArmConnectionLostError(DeviceNotConnectedError, XArm7Error):
    """The link to the controller dropped; no further command can reach the arm."""


class UnsafeActionError(XArm7Error, ValueError):
    """An action the driver will not send (missing keys, NaN or inf); the arm was held instead."""
