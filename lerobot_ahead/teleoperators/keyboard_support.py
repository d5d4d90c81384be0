"""LeRobot's keyboard teleoperator, as used by the xArm 7 teleoperators.

Both xArm teleoperators read keys through LeRobot's own `KeyboardEndEffectorTeleop` (pynput):
its `get_action()` gives `delta_x`, `delta_y`, `delta_z` in {-1, 0, 1} (arrow keys for x/y,
left/right shift for z) and `gripper` in {0 close, 1 stay, 2 open} (left/right ctrl).
"""

from __future__ import annotations

from pathlib import Path

from lerobot.teleoperators.keyboard import KeyboardEndEffectorTeleop, KeyboardEndEffectorTeleopConfig


def open_keyboard(teleop_id: str | None, calibration_dir: Path | None) -> KeyboardEndEffectorTeleop:
    """Create and connect LeRobot's end-effector keyboard teleoperator, or say why it cannot run."""
    keyboard = KeyboardEndEffectorTeleop(
        KeyboardEndEffectorTeleopConfig(id=teleop_id, calibration_dir=calibration_dir, use_gripper=True)
    )
    keyboard.connect()
    if not keyboard.is_connected:
        raise ConnectionError(
            "LeRobot's keyboard teleoperator cannot capture keys here: pynput needs an X11 desktop "
            "session (not Wayland, not headless/SSH), macOS with Input Monitoring allowed, or Windows. "
            "Run from such a session, or use --teleop.type=xarm7_kinesthetic without keyboard_gripper."
        )
    return keyboard


def close_keyboard(keyboard: KeyboardEndEffectorTeleop | None) -> None:
    if keyboard is not None and keyboard.is_connected:
        keyboard.disconnect()


def step_gripper(opening: float, command: float, step: float) -> float:
    """Move the gripper opening target (0 closed .. 1 open) by one key step: 0 close, 2 open.

    Any other command means "stay": LeRobot 0.6.1 reports -1 (not 1) once left ctrl is released.
    """
    direction = {0: -1.0, 2: 1.0}.get(int(command), 0.0)
    return min(1.0, max(0.0, opening + direction * step))
