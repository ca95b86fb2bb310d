"""Simulated camera frames: geometry of what each pixel sees, the floor code, the stereo model."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d.config import CameraConfig, SimConfig
from slam2d.sensors.camera import CameraModel, pose_to_matrix3d, transform3d
from slam2d.sim.camera import WALL_BLUE, decode_floor_position, floor_colour, render_frame
from slam2d.sim.simulate import simulate

MODEL = CameraModel.from_config(CameraConfig(width=120, height=90, fx=98.4, fy=98.4))


@pytest.fixture(scope="module")
def world_and_pose() -> tuple[object, np.ndarray]:
    sim = simulate(SimConfig(steps=50, seed=2))
    return sim.world, sim.truth.poses[20]


def test_floor_pixels_lie_on_the_floor_with_their_colour(world_and_pose: tuple[object, np.ndarray]) -> None:
    world, pose = world_and_pose
    fr = render_frame(world, MODEL, pose)  # type: ignore[arg-type]
    pts, valid = MODEL.points_world(fr.depth, pose_to_matrix3d(pose))
    floor = (fr.surface.reshape(-1) == 1) & valid
    assert floor.sum() > 0.3 * floor.size
    # float32 depth: points within 1e-5 relative of the floor plane
    assert np.max(np.abs(pts[floor, 2])) < 1e-5 * np.nanmax(fr.depth) + 1e-6
    rgb = fr.rgb.reshape(-1, 3)
    same = np.all(np.abs(rgb[floor].astype(int) - floor_colour(pts[floor, :2]).astype(int)) <= 1, axis=1)
    assert same.mean() > 0.999
    # wall pixels: their world point is next to an occupied cell, colour blue is WALL_BLUE
    wall = (fr.surface.reshape(-1) == 2) & valid
    assert wall.sum() > 0
    assert np.all(rgb[wall, 2] == WALL_BLUE)
    cells = world.spec.world_to_cell(pts[wall, :2])  # type: ignore[attr-defined]
    occ = world.occupied  # type: ignore[attr-defined]
    near = np.zeros(cells.shape[0], dtype=bool)
    for dx in (-1, 0, 1):
        for dy in (-1, 0, 1):
            c = cells + np.array([dx, dy])
            inside = world.spec.contains(c)  # type: ignore[attr-defined]
            near[inside] |= occ[c[inside, 1], c[inside, 0]]
    assert near.mean() > 0.99
    assert np.all(0.0 <= pts[wall, 2]) and np.all(pts[wall, 2] <= 2.5 + 1e-4)


def test_stereo_model_and_disparity(world_and_pose: tuple[object, np.ndarray]) -> None:
    world, pose = world_and_pose
    fr = render_frame(world, MODEL, pose)  # type: ignore[arg-type]
    ok = np.isfinite(fr.depth)
    np.testing.assert_allclose(fr.disparity[ok], MODEL.fx * MODEL.baseline / fr.depth[ok], rtol=1e-6)
    z = MODEL.depth_from_disparity(fr.disparity)
    np.testing.assert_allclose(z[ok], fr.depth[ok], rtol=1e-6)
    # seed 002's projection of the back-projected points gives the pixel and the disparity back
    pts, valid = MODEL.backproject(fr.depth)
    uvd = MODEL.project(pts[valid])
    u, v = MODEL.pixel_grid()
    np.testing.assert_allclose(uvd[:, 0], u.reshape(-1)[valid], atol=1e-9)
    np.testing.assert_allclose(uvd[:, 1], v.reshape(-1)[valid], atol=1e-9)
    np.testing.assert_allclose(uvd[:, 2], fr.disparity.reshape(-1)[valid], rtol=1e-6)


def test_mounting_and_optical_axes() -> None:
    """Looking straight ahead from 1 m height, the image centre ray is +x of the robot, v grows down."""
    m = CameraModel.from_config(CameraConfig(width=101, height=101, z=1.0, pitch_deg=0.0, x=0.0))
    T = m.T_robot_optical
    centre = transform3d(T, np.array([[0.0, 0.0, 2.0]]))[0]
    np.testing.assert_allclose(centre, [2.0, 0.0, 1.0], atol=1e-12)
    right = transform3d(T, np.array([[1.0, 0.0, 2.0]]))[0]  # optical +x = robot -y (right)
    np.testing.assert_allclose(right, [2.0, -1.0, 1.0], atol=1e-12)
    down = transform3d(T, np.array([[0.0, 1.0, 2.0]]))[0]  # optical +y = down
    np.testing.assert_allclose(down, [2.0, 0.0, 0.0], atol=1e-12)
    tilted = CameraModel.from_config(CameraConfig(z=1.0, pitch_deg=45.0, x=0.0))
    c = transform3d(tilted.T_robot_optical, np.array([[0.0, 0.0, np.sqrt(2.0)]]))[0]
    np.testing.assert_allclose(c, [1.0, 0.0, 0.0], atol=1e-12)  # positive pitch looks down


def test_floor_code_decodes_and_noise_is_seeded(world_and_pose: tuple[object, np.ndarray]) -> None:
    rng = np.random.default_rng(0)
    xy = rng.uniform(-20, 20, (5000, 2))
    err = np.abs(decode_floor_position(floor_colour(xy), xy) - xy)
    assert np.max(err) < 0.0079  # half a colour level: 4 m / 2 / 255
    # from a reference 2 cm off, the mirror image near a wave's crest can win: never more than 4 cm
    err = np.abs(decode_floor_position(floor_colour(xy), xy + rng.uniform(-0.02, 0.02, xy.shape)) - xy)
    assert np.max(err) < 0.0079 + 0.04 and np.median(err) < 0.004
    world, pose = world_and_pose
    kw = {"depth_noise_k": 1.6e-3, "disparity_noise": 0.25, "colour_noise": 3.0}
    a = render_frame(world, MODEL, pose, np.random.default_rng(5), **kw)  # type: ignore[arg-type]
    b = render_frame(world, MODEL, pose, np.random.default_rng(5), **kw)  # type: ignore[arg-type]
    c = render_frame(world, MODEL, pose)  # type: ignore[arg-type]
    np.testing.assert_array_equal(a.depth, b.depth)
    np.testing.assert_array_equal(a.rgb, b.rgb)
    ok = np.isfinite(c.depth)
    rel = (a.depth[ok] - c.depth[ok]) / c.depth[ok] ** 2
    assert 1.2e-3 < np.std(rel) < 2.0e-3  # std k z^2 with k = 1.6e-3
    assert np.all(np.mod(a.disparity[np.isfinite(a.disparity)] * 16.0, 1.0) == 0.0)  # 1/16 px steps


def test_block_matching_recovers_disparity(world_and_pose: tuple[object, np.ndarray]) -> None:
    from slam2d.sensors.stereo import block_matching

    world, pose = world_and_pose
    rng = np.random.default_rng(2)
    left = render_frame(world, MODEL, pose, rng, colour_noise=3.0)  # type: ignore[arg-type]
    right = render_frame(world, MODEL.right_camera(), pose, rng, colour_noise=3.0)  # type: ignore[arg-type]
    d = block_matching(left.rgb, right.rgb, int(np.ceil(MODEL.fx * MODEL.baseline / 0.3)))
    ok = np.isfinite(d) & np.isfinite(left.disparity)
    err = np.abs(d[ok] - left.disparity[ok])
    print(f"matched {ok.mean():.2f} of the pixels, median error {np.median(err):.3f} px")
    assert ok.mean() > 0.25
    assert np.median(err) < 0.3
    assert np.mean(err > 1.0) < 0.03
    # nonsense input (the right image of another place) matches almost nothing consistently
    other = render_frame(world, MODEL, pose + np.array([0.0, 0.0, 1.5]))  # type: ignore[arg-type]
    junk = block_matching(left.rgb, other.rgb, 40)
    assert np.isfinite(junk).mean() < 0.5 * ok.mean()
