"""Exact ground-truth optical flow of a rendered MuJoCo camera image, from known rigid-body motion.

AHEAD conditions its world model on per-token motion (paper, Appendix A "Motion Estimation Details",
Eq. velocity-pool): a dense optical flow field between consecutive observations is average pooled over
the VLA's 16x16 patch grid (N = 196 tokens at 224x224) into one velocity per patch. At run time the flow
comes from an estimator (DIS, RAFT); this module computes the *true* flow of the rendered image so that
estimators, experts and oracles can be scored against it. It is privileged information: never feed it
to a policy.

Method. At frame t the renderer gives each pixel a z-depth and a geom id. Each pixel centre
(u + 0.5, v + 0.5) is back-projected to a world point and expressed in the frame of the body owning
the geom. At frame t+1 the point is carried by its body's new pose back to world and projected with the
camera pose at t+1: flow = projected(t+1) - pixel(t). Pixels showing no geom (sky) are points at
infinity: they move only with the camera's rotation. The flow is the forward flow of every visible
surface point, also where that point becomes hidden at t+1 (occlusions are not masked).

Conventions. Pixel coordinates: x right, y down, origin at the top-left corner of the image, so pixel
(row v, column u) has its centre at (u + 0.5, v + 0.5). MuJoCo cameras look along their local -z with
local +y up and +x right; `data.cam_xmat` holds those axes as columns in world coordinates. The
renderer's depth is the distance along the optical axis (z-depth), not along the ray. Intrinsics are
read from the frustum MuJoCo itself renders with, so both `fovy` cameras (vertical field of view,
square pixels: fx = fy = H / (2 tan(fovy / 2))) and `sensorsize`/`focal` cameras are exact.

The flow matches the image MuJoCo draws from `data`, which uses the kinematics stored in `data`
(`xpos`, `xmat`, `cam_xpos`); after `mj_step` those lag `qpos` by one step unless `mj_forward` (or
`mj_kinematics`) is called, but render and flow see the same poses either way.
"""

from dataclasses import dataclass
from functools import lru_cache

import mujoco
import numpy as np

NO_BODY = -1  # body id of pixels that show no geom (background, or a non-geom object such as a flex)


@dataclass(frozen=True)
class PinholeIntrinsics:
    """Pixel-space pinhole model of one rendered image: x right, y down, origin at the top-left corner."""

    focal_x_px: float
    focal_y_px: float
    principal_x_px: float
    principal_y_px: float
    width: int
    height: int


@dataclass(frozen=True)
class CameraPose:
    """A camera's pose in world: position and the camera-to-world rotation (columns = camera x, y, z)."""

    position_world: np.ndarray  # (3,)
    rotation_camera_to_world: np.ndarray  # (3, 3)


@dataclass(frozen=True)
class FlowCapture:
    """What one frame needs for ground-truth flow to a later state; arrays are read-only.

    `body_id` is the body owning the geom seen at each pixel (`NO_BODY` where no geom is seen);
    `points_body` is that pixel's surface point in its body's frame at capture time (NaN where no body).
    """

    body_id: np.ndarray  # (H, W) int32
    points_body: np.ndarray  # (H, W, 3) float64
    camera_pose: CameraPose
    intrinsics: PinholeIntrinsics

    @property
    def image_size(self) -> tuple[int, int]:
        """(height, width) of the captured image."""
        return self.intrinsics.height, self.intrinsics.width


def camera_id(model: mujoco.MjModel, camera: str | int) -> int:
    """Id of a model camera given by name or id; the free camera (-1) is not supported."""
    cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) if isinstance(camera, str) else camera
    if not 0 <= cam_id < model.ncam:
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
        raise ValueError(f"camera {camera!r} is not a model camera; the model has {names}")
    return int(cam_id)


def camera_pose(data: mujoco.MjData, cam_id: int) -> CameraPose:
    """Copy of a camera's current world pose from `data.cam_xpos` / `data.cam_xmat`."""
    return CameraPose(
        position_world=data.cam_xpos[cam_id].copy(),
        rotation_camera_to_world=data.cam_xmat[cam_id].reshape(3, 3).copy(),
    )


def intrinsics_from_frustum(gl_camera: mujoco.MjvGLCamera, width: int, height: int) -> PinholeIntrinsics:
    """Pinhole intrinsics of the OpenGL frustum MuJoCo renders a `width` x `height` image with.

    MuJoCo calls glFrustum(center - w, center + w, bottom, top, near, far), where the half-width w is
    `frustum_width` for `sensorsize` cameras, and 0.5 * aspect * (top - bottom) for `fovy` cameras
    (which store 0 there: the vertical field of view is kept and the horizontal one follows the aspect).
    """
    if gl_camera.orthographic:
        raise ValueError("orthographic cameras are not supported: ground-truth flow needs a pinhole camera")
    near, top, bottom = gl_camera.frustum_near, gl_camera.frustum_top, gl_camera.frustum_bottom
    half_width = gl_camera.frustum_width or 0.5 * (width / height) * (top - bottom)
    return PinholeIntrinsics(
        focal_x_px=width * near / (2.0 * half_width),
        focal_y_px=height * near / (top - bottom),
        principal_x_px=width * (half_width - gl_camera.frustum_center) / (2.0 * half_width),
        principal_y_px=height * top / (top - bottom),
        width=width,
        height=height,
    )


def _read_only(array: np.ndarray) -> np.ndarray:
    array.flags.writeable = False
    return array


@lru_cache(maxsize=8)
def pixel_centres(intrinsics: PinholeIntrinsics) -> np.ndarray:
    """(H, W, 2) read-only pixel-centre coordinates (u + 0.5, v + 0.5): channel 0 = x right, 1 = y down."""
    x = np.arange(intrinsics.width, dtype=np.float64) + 0.5
    y = np.arange(intrinsics.height, dtype=np.float64) + 0.5
    return _read_only(np.stack(np.meshgrid(x, y, indexing="xy"), axis=-1))  # (H, W, 2)


@lru_cache(maxsize=8)
def _rays_camera(intrinsics: PinholeIntrinsics) -> np.ndarray:
    """(H, W, 3) read-only camera-frame ray through each pixel centre, scaled to camera z = -1."""
    pixels = pixel_centres(intrinsics)  # (H, W, 2)
    x_cam = (pixels[..., 0] - intrinsics.principal_x_px) / intrinsics.focal_x_px
    y_cam = -(pixels[..., 1] - intrinsics.principal_y_px) / intrinsics.focal_y_px  # image y down, camera y up
    return _read_only(np.stack([x_cam, y_cam, -np.ones_like(x_cam)], axis=-1))


def ray_directions_world(pose: CameraPose, intrinsics: PinholeIntrinsics) -> np.ndarray:
    """(H, W, 3) world direction through each pixel centre, scaled to unit z-depth (camera z = -1)."""
    return _rays_camera(intrinsics) @ pose.rotation_camera_to_world.T


def project_world_points(
    points_world: np.ndarray, pose: CameraPose, intrinsics: PinholeIntrinsics
) -> tuple[np.ndarray, np.ndarray]:
    """Project (..., 3) world points to (..., 2) pixel coordinates and (...,) z-depth in front of the camera.

    Pixel coordinates follow `pixel_centres` (pixel (v, u) spans [u, u + 1) x [v, v + 1)). Points with
    depth <= 0 are behind the camera: their pixel coordinates are meaningless and the caller must mask them.
    """
    points_cam = (points_world - pose.position_world) @ pose.rotation_camera_to_world  # (..., 3)
    depth = -points_cam[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = intrinsics.principal_x_px + intrinsics.focal_x_px * points_cam[..., 0] / depth
        y = intrinsics.principal_y_px - intrinsics.focal_y_px * points_cam[..., 1] / depth
    return np.stack([x, y], axis=-1), depth


def capture_frame(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    renderer: mujoco.Renderer,
    camera: str | int,
    scene_option: mujoco.MjvOption | None = None,
) -> FlowCapture:
    """Render depth and segmentation of the current state and capture what flow to a later state needs.

    The renderer must have the image's width and height (hence `<visual><global offwidth offheight/>`
    at least that large); pass the same `scene_option` as for the RGB image so the same geoms are seen.
    Cost at 224x224 with `<quality offsamples="0" shadowsize="0"/>`: one scene update, two renders
    (depth, segmentation) and ~4 ms of numpy, ~10 ms in all on our 2-core dev CPU, where one RGB render
    takes ~2.5 ms (DESIGN.md quotes ~1.2 ms on an unloaded machine). Call it at the state of the RGB
    observation; the renderer is left in RGB mode with its scene updated for this camera.
    """
    cam_id = camera_id(model, camera)
    renderer.update_scene(data, camera=cam_id, scene_option=scene_option)
    intrinsics = intrinsics_from_frustum(renderer.scene.camera[0], renderer.width, renderer.height)
    renderer.enable_depth_rendering()
    depth = renderer.render().astype(np.float64)  # (H, W) z-depth
    renderer.enable_segmentation_rendering()
    segmentation = renderer.render()  # (H, W, 2): object id, object type; -1 for background
    renderer.disable_segmentation_rendering()

    is_geom = segmentation[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)  # an enum would compare per element
    body_id = np.where(is_geom, model.geom_bodyid[np.where(is_geom, segmentation[..., 0], 0)], NO_BODY)
    pose = camera_pose(data, cam_id)
    points_world = ray_directions_world(pose, intrinsics) * depth[..., None]  # (H, W, 3)
    points_world += pose.position_world
    points_body = _world_to_body(points_world, body_id, data)
    return FlowCapture(
        body_id=_read_only(body_id.astype(np.int32)),
        points_body=_read_only(points_body),
        camera_pose=pose,
        intrinsics=intrinsics,
    )


def _body_frames_per_pixel(body_id: np.ndarray, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
    """Each pixel's body-to-world rotation (N, 3, 3) and position (N, 3), N = H * W, from `data` now.

    NO_BODY pixels get the world body's identity frame; callers overwrite them. `np.take` is ~4x faster
    than fancy indexing here.
    """
    index = np.maximum(body_id, 0).ravel()  # (N,)
    return np.take(data.xmat, index, axis=0).reshape(-1, 3, 3), np.take(data.xpos, index, axis=0)


def _world_to_body(points_world: np.ndarray, body_id: np.ndarray, data: mujoco.MjData) -> np.ndarray:
    """(H, W, 3) points in their body's frame; NaN where body_id is NO_BODY."""
    rotations, positions = _body_frames_per_pixel(body_id, data)
    offsets = points_world.reshape(-1, 3) - positions  # (N, 3)
    # x_body = R_bodyᵀ (x_world - p_body), with R_body = xmat (body-to-world).
    points_body = np.einsum("nji,nj->ni", rotations, offsets).reshape(points_world.shape)
    points_body[body_id == NO_BODY] = np.nan
    return points_body


def ground_truth_flow(
    previous: FlowCapture, model: mujoco.MjModel, data: mujoco.MjData, camera: str | int
) -> np.ndarray:
    """(H, W, 2) float32 flow in pixels from the captured frame to the state now in `data`; no rendering.

    Channel 0 = +x (right), channel 1 = +y (down): a pixel's content at t is at pixel + flow at t+1.
    Static geoms (the world body) and the background move only with the camera, so their flow is zero
    for a fixed camera. Pixels whose point ends up behind the camera get NaN. Cost at 224x224: ~5 ms
    of numpy on our 2-core dev CPU.
    """
    pose_now = camera_pose(data, camera_id(model, camera))
    rotations, positions = _body_frames_per_pixel(previous.body_id, data)  # (N, 3, 3), (N, 3)
    points_world = np.einsum("nij,nj->ni", rotations, previous.points_body.reshape(-1, 3)) + positions
    points_world = points_world.reshape(previous.points_body.shape)  # (H, W, 3)
    # Background is at infinity: a point one unit along the old ray from the new camera centre projects
    # to the same pixel as the direction itself, so only camera rotation moves it.
    background = previous.body_id == NO_BODY
    rays_world = _rays_camera(previous.intrinsics)[background] @ previous.camera_pose.rotation_camera_to_world.T
    points_world[background] = pose_now.position_world + rays_world
    pixels_now, depth_now = project_world_points(points_world, pose_now, previous.intrinsics)
    flow = pixels_now - pixel_centres(previous.intrinsics)  # (H, W, 2)
    flow[depth_now <= 0] = np.nan
    return flow.astype(np.float32)


def pool_flow_to_patches(flow: np.ndarray, patch_size: int = 16) -> np.ndarray:
    """Average (H, W, 2) flow over non-overlapping patch_size x patch_size patches -> (H/p, W/p, 2).

    Paper Appendix A, Eq. velocity-pool: V_i = AvgPool_i(F), one velocity per VLA patch token
    (14 x 14 = 196 tokens for a 224x224 image and 16x16 patches). NaN flow propagates to its patch.
    """
    if flow.ndim != 3 or flow.shape[-1] != 2:
        raise ValueError(f"flow must have shape (H, W, 2), got {flow.shape}")
    height, width = flow.shape[:2]
    if patch_size <= 0 or height % patch_size or width % patch_size:
        raise ValueError(f"flow of size {height}x{width} (HxW) is not divisible into {patch_size}x{patch_size} patches")
    patches = flow.reshape(height // patch_size, patch_size, width // patch_size, patch_size, 2)
    return patches.mean(axis=(1, 3), dtype=np.float64).astype(flow.dtype)
