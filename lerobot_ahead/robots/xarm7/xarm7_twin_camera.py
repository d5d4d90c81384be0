"""`XArm7TwinCamera`: a LeRobot `Camera` whose frames are the xArm 7 twin's rendered camera.

Paper: Appendix B "Camera". The frame is an RGB uint8 array (height, width, 3) of the twin's scene
at the current simulated time (in lock-step, the time of the last servo command), rendered on the
calling thread. `read`, `async_read` and `read_latest` all render a fresh frame: the twin has no
frame buffer, and a stale frame would break the lock-step determinism.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from lerobot.cameras import Camera
from lerobot.utils.errors import DeviceNotConnectedError

from .config_xarm7_twin_camera import XArm7TwinCameraConfig


class XArm7TwinCamera(Camera):
    """Reads frames from the twin at `config.ip` (or the robot's twin); see the module docstring."""

    def __init__(self, config: XArm7TwinCameraConfig):
        super().__init__(config)
        self.config = config
        self._twin: Any = None

    @property
    def is_connected(self) -> bool:
        return self._twin is not None

    @staticmethod
    def find_cameras() -> list[dict[str, Any]]:
        from .mujoco_sdk import _TWINS

        return [{"type": "xarm7_twin", "id": address} for address in sorted(_TWINS)]

    def connect(self, warmup: bool = True) -> None:
        from .mujoco_sdk import find_twin

        self._twin = find_twin(self.config.ip)
        if warmup:
            self.read()

    def read(self) -> np.ndarray:
        if self._twin is None:
            raise DeviceNotConnectedError(f"{self} is not connected; call connect() after the robot connects.")
        return self._twin.render(self.config.height, self.config.width, self.config.camera_name)

    def async_read(self, timeout_ms: float = 200) -> np.ndarray:
        return self.read()

    def read_latest(self, max_age_ms: int = 500) -> np.ndarray:
        return self.read()

    def disconnect(self) -> None:
        self._twin = None

    def __str__(self) -> str:
        return f"XArm7TwinCamera({self.config.ip or 'the robot twin'}:{self.config.camera_name})"
