"""`--robot.cameras='{front: {type: xarm7_twin}}'`: the xArm 7 twin's fixed third-person camera.

Paper: Appendix B "Camera" (a RealSense D435 on a tripod about 1.2 m from the base, RGB only,
downsampled to 224 x 224). On the twin the frame is rendered from the scene's camera ``front`` at
the current simulated time; LeRobot's camera factory finds `XArm7TwinCamera` in
`xarm7_twin_camera.py` by the naming convention (config `FooConfig` -> class `Foo`).
"""

from __future__ import annotations

from dataclasses import dataclass

from lerobot.cameras import CameraConfig


@CameraConfig.register_subclass("xarm7_twin")
@dataclass(kw_only=True)
class XArm7TwinCameraConfig(CameraConfig):
    """Settings of `XArm7TwinCamera`.

    ip: the twin's address, as `--robot.ip`; None picks the twin the latest SDK client connected to,
        which is the robot's own (it connects its SDK client, creating the twin, just before its cameras).
    camera_name: the MJCF camera to render ("front", the lab's tripod camera).
    width, height: image size; at most the twin's `image_size` (224 by default).
    fps: nominal frame rate (frames are rendered on demand at the simulated time).
    """

    ip: str | None = None
    camera_name: str = "front"
    fps: int | None = 30
    width: int | None = 224
    height: int | None = 224

    def __post_init__(self) -> None:
        if (self.width or 0) <= 0 or (self.height or 0) <= 0:
            raise ValueError(f"xarm7_twin camera needs width and height > 0, got {self.width} x {self.height}.")
