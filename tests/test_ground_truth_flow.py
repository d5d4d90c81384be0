"""Tests for lerobot_ahead.sim.ground_truth_flow on a tiny top-down MuJoCo scene."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")  # osmesa and glfw fail on our machines

from collections.abc import Iterator
from contextlib import contextmanager

import cv2
import mujoco
import numpy as np
import pytest

from lerobot_ahead.sim.ground_truth_flow import (
    NO_BODY,
    FlowCapture,
    capture_frame,
    ground_truth_flow,
    pool_flow_to_patches,
    project_world_points,
)

SIZE = 224
CAMERA = "top"
SENSOR_CAMERA = "sensor"  # a camera given by sensor size and focal length, off-centre principal point
CAMERA_HEIGHT = 1.5
TILE_HEIGHT = 0.2  # tile body origin above the floor
TILE_HALF_THICKNESS = 0.01
TOP_FACE_DEPTH = CAMERA_HEIGHT - TILE_HEIGHT - TILE_HALF_THICKNESS

# The camera looks straight down (-z world): image right = world +x, image down = world -y.
# The floor (0.5 m half-size) does not fill the view, so the image corners show background.
SCENE_XML = f"""
<mujoco>
  <visual>
    <global offwidth="{SIZE}" offheight="{SIZE}"/>
    <quality offsamples="0" shadowsize="0"/>
  </visual>
  <asset>
    <texture name="checker" type="2d" builtin="checker" rgb1="0.9 0.9 0.9" rgb2="0.1 0.2 0.6"
             mark="random" random="0.2" markrgb="0.9 0.3 0.1" width="64" height="64"/>
    <material name="tile" texture="checker" texrepeat="3 2" specular="0" shininess="0"/>
  </asset>
  <worldbody>
    <light directional="true" pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="0.5 0.5 0.01" rgba="0.4 0.4 0.4 1"/>
    <camera name="{CAMERA}" pos="0 0 {CAMERA_HEIGHT}" fovy="45"/>
    <camera name="{SENSOR_CAMERA}" pos="0 0 {CAMERA_HEIGHT}" sensorsize="0.006 0.004" focal="0.004 0.005"
            principalpixel="20 -10" resolution="{SIZE} {SIZE}"/>
    <body name="tile" pos="0.05 0.02 {TILE_HEIGHT}">
      <joint name="tile_x" type="slide" axis="1 0 0"/>
      <joint name="tile_y" type="slide" axis="0 1 0"/>
      <joint name="tile_yaw" type="hinge" axis="0 0 1"/>
      <geom name="tile" type="box" size="0.16 0.12 {TILE_HALF_THICKNESS}" material="tile"/>
    </body>
    <body name="marker" pos="-0.2 0.15 0.1">
      <geom name="marker" type="sphere" size="0.015" rgba="1 0 0 1"/>
    </body>
  </worldbody>
</mujoco>
"""


@pytest.fixture(scope="module")
def model() -> mujoco.MjModel:
    return mujoco.MjModel.from_xml_string(SCENE_XML)


@pytest.fixture(scope="module")
def renderer(model: mujoco.MjModel) -> Iterator[mujoco.Renderer]:
    with mujoco.Renderer(model, SIZE, SIZE) as shared_renderer:
        yield shared_renderer


def _data_at(model: mujoco.MjModel, x: float = 0.0, y: float = 0.0, yaw: float = 0.0) -> mujoco.MjData:
    data = mujoco.MjData(model)
    data.qpos[:] = [x, y, yaw]
    mujoco.mj_forward(model, data)
    return data


def _move(model: mujoco.MjModel, data: mujoco.MjData, x: float, y: float, yaw: float) -> None:
    data.qpos[:] = [x, y, yaw]
    mujoco.mj_forward(model, data)


def _body(model: mujoco.MjModel, name: str) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)


def _top_face(model: mujoco.MjModel, capture: FlowCapture) -> np.ndarray:
    """(H, W) mask of pixels on the tile's top face (constant depth, parallel to the image)."""
    on_tile = capture.body_id == _body(model, "tile")
    height_in_body = np.where(on_tile, capture.points_body[..., 2], 0.0)
    return on_tile & (np.abs(height_in_body - TILE_HALF_THICKNESS) < 1e-3)


def _pixel_offsets_from(capture: FlowCapture, point_world: np.ndarray) -> np.ndarray:
    """(H, W, 2) offsets of each pixel centre from the projection of a world point."""
    centre_px, _ = project_world_points(point_world, capture.camera_pose, capture.intrinsics)
    v, u = np.mgrid[: capture.image_size[0], : capture.image_size[1]]
    return np.stack([u + 0.5, v + 0.5], axis=-1) - centre_px


@pytest.mark.parametrize(("width", "height"), [(SIZE, SIZE), (160, 96), (96, 160)])
def test_projection_matches_rendered_segmentation(model: mujoco.MjModel, width: int, height: int) -> None:
    data = _data_at(model)
    with mujoco.Renderer(model, height, width) as small_renderer:
        capture = capture_frame(model, data, small_renderer, CAMERA)
    focal = 0.5 * height / np.tan(np.deg2rad(model.camera(CAMERA).fovy[0]) / 2)
    assert capture.intrinsics.focal_x_px == pytest.approx(focal, rel=1e-5)
    assert capture.intrinsics.focal_y_px == pytest.approx(focal, rel=1e-5)
    assert (capture.intrinsics.principal_x_px, capture.intrinsics.principal_y_px) == pytest.approx(
        (width / 2, height / 2), abs=1e-4
    )
    rows, cols = np.nonzero(capture.body_id == _body(model, "marker"))
    centroid_px = np.array([cols.mean() + 0.5, rows.mean() + 0.5])
    projected_px, depth = project_world_points(
        data.xpos[_body(model, "marker")], capture.camera_pose, capture.intrinsics
    )
    assert depth == pytest.approx(CAMERA_HEIGHT - 0.1)
    np.testing.assert_allclose(projected_px, centroid_px, atol=0.3)
    # The marker is at world (-0.2, +0.15): left of and above the image centre.
    assert projected_px[0] < width / 2 and projected_px[1] < height / 2


def test_projection_with_sensor_camera(model: mujoco.MjModel, renderer: mujoco.Renderer) -> None:
    data = _data_at(model)
    capture = capture_frame(model, data, renderer, SENSOR_CAMERA)
    intrinsics = capture.intrinsics
    assert intrinsics.focal_x_px == pytest.approx(SIZE * 0.004 / 0.006, rel=1e-5)  # non-square pixels
    assert intrinsics.focal_y_px == pytest.approx(SIZE * 0.005 / 0.004, rel=1e-5)
    # MuJoCo renders principalpixel="20 -10" with the principal point 20 px left and 10 px down.
    assert (intrinsics.principal_x_px, intrinsics.principal_y_px) == pytest.approx((SIZE / 2 - 20, SIZE / 2 + 10))
    rows, cols = np.nonzero(capture.body_id == _body(model, "marker"))
    projected_px, _ = project_world_points(data.xpos[_body(model, "marker")], capture.camera_pose, intrinsics)
    np.testing.assert_allclose(projected_px, [cols.mean() + 0.5, rows.mean() + 0.5], atol=0.3)


def test_pure_translation_gives_analytic_shift(model: mujoco.MjModel, renderer: mujoco.Renderer) -> None:
    data = _data_at(model)
    capture = capture_frame(model, data, renderer, CAMERA)
    dx, dy = 0.03, -0.02  # world metres: right and towards the image bottom
    _move(model, data, dx, dy, 0.0)
    flow = ground_truth_flow(capture, model, data, CAMERA)
    assert flow.shape == (SIZE, SIZE, 2) and flow.dtype == np.float32

    top_face = _top_face(model, capture)
    assert top_face.sum() > 1000
    focal = capture.intrinsics.focal_x_px
    expected = np.array([focal * dx / TOP_FACE_DEPTH, -focal * dy / TOP_FACE_DEPTH])  # (+x, +y down)
    assert expected[0] > 5 and expected[1] > 3
    np.testing.assert_allclose(flow[top_face], np.broadcast_to(expected, flow[top_face].shape), atol=1e-2)

    static = capture.body_id != _body(model, "tile")
    assert (capture.body_id == NO_BODY).any() and (capture.body_id == 0).any()
    assert np.abs(flow[static]).max() < 1e-4

    patches = pool_flow_to_patches(flow)  # (14, 14, 2)
    inside = pool_flow_to_patches(np.repeat(top_face[..., None], 2, axis=-1).astype(np.float32))[..., 0] == 1
    assert inside.sum() >= 4  # whole patches on the top face pool to the analytic shift
    np.testing.assert_allclose(patches[inside], np.broadcast_to(expected, patches[inside].shape), atol=1e-2)


def test_flow_warps_frame_onto_next_frame(model: mujoco.MjModel, renderer: mujoco.Renderer) -> None:
    data = _data_at(model, x=-0.01, y=0.01, yaw=-0.2)
    renderer.update_scene(data, camera=CAMERA)
    frame_t = renderer.render().astype(np.float32)  # (H, W, 3)
    capture = capture_frame(model, data, renderer, CAMERA)
    _move(model, data, 0.015, -0.005, -0.08)
    renderer.update_scene(data, camera=CAMERA)
    frame_next = renderer.render().astype(np.float32)  # (H, W, 3)
    flow = ground_truth_flow(capture, model, data, CAMERA)
    assert np.isfinite(flow).all()

    # Interior of the top face: away from the silhouette, where bilinear sampling mixes tile and floor.
    interior = cv2.erode(_top_face(model, capture).astype(np.uint8), np.ones((5, 5), np.uint8)).astype(bool)

    def warp_error(offset_px: tuple[float, float]) -> float:
        """Mean |frame t - frame t+1 sampled at pixel + flow + offset| over the interior, in 0-255 units."""
        # cv2.remap puts pixel centres at integer coordinates, so pixel (v, u) samples at (u, v) + flow.
        v, u = np.mgrid[:SIZE, :SIZE].astype(np.float32)
        map_x = u + flow[..., 0] + np.float32(offset_px[0])
        map_y = v + flow[..., 1] + np.float32(offset_px[1])
        warped = cv2.remap(frame_next, map_x, map_y, cv2.INTER_LINEAR)  # (H, W, 3)
        return float(np.abs(warped - frame_t)[interior].mean())

    baseline_error = float(np.abs(frame_next - frame_t)[interior].mean())  # zero flow
    error = warp_error((0.0, 0.0))
    # Residual error is rasterisation and texture sampling (no anti-aliasing), not a flow offset:
    # shifting the flow by half a pixel in any direction makes the warp clearly worse.
    assert error < 0.15 * baseline_error
    for offset_px in [(0.5, 0.0), (-0.5, 0.0), (0.0, 0.5), (0.0, -0.5)]:
        assert error < 0.8 * warp_error(offset_px), offset_px


def test_body_rotation_about_camera_axis(model: mujoco.MjModel, renderer: mujoco.Renderer) -> None:
    start_yaw, yaw = 0.3, 0.1  # start turned, so body frame and world differ; then turn by `yaw`
    data = _data_at(model, yaw=start_yaw)
    capture = capture_frame(model, data, renderer, CAMERA)
    # Counter-clockwise about world +z, i.e. counter-clockwise as seen by the camera above.
    _move(model, data, 0.0, 0.0, start_yaw + yaw)
    flow = ground_truth_flow(capture, model, data, CAMERA)

    top_face = _top_face(model, capture)
    offsets = _pixel_offsets_from(capture, data.xpos[_body(model, "tile")])[top_face]  # (P, 2)
    c, s = np.cos(yaw), np.sin(yaw)
    # Image y points down, so a counter-clockwise turn on screen is [[c, s], [-s, c]] in (x, y).
    expected = offsets @ np.array([[c, s], [-s, c]]).T - offsets
    np.testing.assert_allclose(flow[top_face], expected, atol=2e-2)
    right_of_axis = offsets[:, 0] > 20
    assert (flow[top_face][right_of_axis, 1] < 0).all()  # the right side moves up the screen


@contextmanager
def _camera_flow(
    model: mujoco.MjModel,
    renderer: mujoco.Renderer,
    pos: list[float] | None = None,
    quat: list[float] | None = None,
) -> Iterator[tuple[FlowCapture, np.ndarray]]:
    """Yield (capture, flow) for a static scene while the camera moves to `pos` / `quat`; then restore it."""
    cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, CAMERA)
    original_pos, original_quat = model.cam_pos[cam_id].copy(), model.cam_quat[cam_id].copy()
    try:
        data = _data_at(model)
        capture = capture_frame(model, data, renderer, CAMERA)
        model.cam_pos[cam_id] = original_pos if pos is None else pos
        model.cam_quat[cam_id] = original_quat if quat is None else quat
        mujoco.mj_forward(model, data)
        yield capture, ground_truth_flow(capture, model, data, CAMERA)
    finally:
        model.cam_pos[cam_id], model.cam_quat[cam_id] = original_pos, original_quat


def test_camera_roll_moves_static_scene_and_background(model: mujoco.MjModel, renderer: mujoco.Renderer) -> None:
    roll = 0.05  # camera turns counter-clockwise about its own +z (pointing back, out of the screen)
    with _camera_flow(model, renderer, quat=[np.cos(roll / 2), 0.0, 0.0, np.sin(roll / 2)]) as result:
        capture, flow = result
    offsets = _pixel_offsets_from(capture, capture.camera_pose.position_world - [0.0, 0.0, 1.0])
    c, s = np.cos(roll), np.sin(roll)
    # The scene turns the other way: clockwise on screen, [[c, -s], [s, c]] in (x, y) with y down.
    expected = offsets @ np.array([[c, -s], [s, c]]).T - offsets
    assert (capture.body_id == NO_BODY).sum() > 500  # background at infinity is covered too
    np.testing.assert_allclose(flow, expected, atol=1e-3)
    assert flow[0, -1, 1] > 0  # the top-right corner moves down


def test_camera_translation_gives_parallax(model: mujoco.MjModel, renderer: mujoco.Renderer) -> None:
    dx = 0.04  # camera slides right: near things shift left more than far ones, infinity stays put
    with _camera_flow(model, renderer, pos=[dx, 0.0, CAMERA_HEIGHT]) as (capture, flow):
        pass
    focal = capture.intrinsics.focal_x_px
    floor = capture.body_id == 0
    np.testing.assert_allclose(flow[floor] - [-focal * dx / CAMERA_HEIGHT, 0.0], 0.0, atol=1e-2)
    top_face_error = flow[_top_face(model, capture)] - [-focal * dx / TOP_FACE_DEPTH, 0.0]
    np.testing.assert_allclose(top_face_error, 0.0, atol=1e-2)
    np.testing.assert_allclose(flow[capture.body_id == NO_BODY], 0.0, atol=1e-6)


def test_points_behind_the_camera_get_nan(model: mujoco.MjModel, renderer: mujoco.Renderer) -> None:
    with _camera_flow(model, renderer, pos=[0.0, 0.0, 0.15]) as (capture, flow):
        pass  # the camera drops below the tile, which is now behind it
    assert np.isnan(flow[capture.body_id == _body(model, "tile")]).all()
    assert np.isfinite(flow[capture.body_id != _body(model, "tile")]).all()


def test_pooling_constant_flow_and_size_errors() -> None:
    flow = np.broadcast_to(np.array([1.5, -2.0], np.float32), (SIZE, SIZE, 2))
    patches = pool_flow_to_patches(flow)
    assert patches.shape == (14, 14, 2)  # N = 196 tokens, paper Appendix A
    np.testing.assert_allclose(patches, np.broadcast_to([1.5, -2.0], (14, 14, 2)))
    with pytest.raises(ValueError, match=r"225x224"):
        pool_flow_to_patches(np.zeros((225, SIZE, 2), np.float32))
    with pytest.raises(ValueError, match=r"224x100"):
        pool_flow_to_patches(np.zeros((SIZE, 100, 2), np.float32))
    with pytest.raises(ValueError, match=r"\(224, 224\)"):
        pool_flow_to_patches(np.zeros((SIZE, SIZE), np.float32))
