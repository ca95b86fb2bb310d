"""Texture maps from simulated RGB-D and stereo frames: colours land where they truly are."""

from __future__ import annotations

import numpy as np
import pytest

from slam2d.config import CameraConfig, SimConfig, TextureConfig
from slam2d.io.map_files import write_texture_png
from slam2d.maps.texture import TextureMap, frame_depth, texture_from_frames
from slam2d.sensors.camera import CameraModel
from slam2d.sim.camera import WALL_BLUE, decode_floor_position, render_frame
from slam2d.sim.simulate import SimResult, simulate
from slam2d.types import CameraFrame

W, H = 160, 120
MODEL = CameraModel.from_config(CameraConfig(width=W, height=H, fx=131.25, fy=131.25))
CFG = TextureConfig()
STEP = 10


@pytest.fixture(scope="module")
def sim() -> SimResult:
    return simulate(SimConfig(steps=300, seed=1))


def _frames(sim: SimResult, stereo: bool, noisy: bool) -> list[CameraFrame]:
    rng = np.random.default_rng(7)
    out = []
    for k in range(0, sim.truth.poses.shape[0], STEP):
        fr = render_frame(
            sim.world,
            MODEL,
            sim.truth.poses[k],
            rng,
            depth_noise_k=1.6e-3 if noisy else 0.0,
            disparity_noise=0.25 if noisy else 0.0,
            colour_noise=3.0 if noisy else 0.0,
        )
        stamp = float(sim.truth.stamps[k])
        out.append(
            CameraFrame(stamp, fr.rgb, disparity=fr.disparity)
            if stereo
            else CameraFrame(stamp, fr.rgb, depth=fr.depth)
        )
    return out


def _within_one_cell(tex: TextureMap) -> float:
    """Fraction of coloured cells whose mean colour truly lies within one cell (3x3) of the cell."""
    iy, ix = np.nonzero(tex.coloured())
    cells = np.stack([ix, iy], axis=1)
    centres = tex.spec.cell_to_world(cells)
    true_pos = decode_floor_position(tex.mean_colour()[iy, ix], centres)
    off = tex.spec.world_to_cell(true_pos) - cells
    return float(np.mean(np.all(np.abs(off) <= 1, axis=1)))


@pytest.mark.parametrize("stereo", [False, True], ids=["rgbd", "stereo"])
@pytest.mark.parametrize("noisy", [False, True], ids=["exact", "noisy"])
def test_colours_land_within_one_cell(sim: SimResult, stereo: bool, noisy: bool) -> None:
    frames = _frames(sim, stereo, noisy)
    poses = sim.truth.poses[::STEP]
    tex = texture_from_frames(frames, poses, MODEL, CFG)
    n = int(tex.coloured().sum())
    frac = _within_one_cell(tex)
    print(f"stereo={stereo} noisy={noisy}: {n} coloured cells, {100 * frac:.2f} % within one cell")
    assert n > 5000  # a 0.05 m grid over several square metres of floor
    assert frac >= 0.95
    # wall pixels above the floor threshold must not be painted: the wall's blue stays rare
    wall_cells = np.mean(tex.mean_colour()[tex.coloured()][:, 2] > 0.5 * (200 + WALL_BLUE))
    assert wall_cells < 0.05


def test_other_camera_mount(sim: SimResult) -> None:
    """An off-centre, yawed, steeper camera higher up: the extrinsics chain still lands the colours."""
    cam = CameraConfig(
        width=W, height=H, fx=131.25, fy=131.25, x=0.3, y=0.12, z=0.9, pitch_deg=35.0, yaw_deg=30.0
    )
    model = CameraModel.from_config(cam)
    rng = np.random.default_rng(3)
    poses = sim.truth.poses[::STEP]
    frames = [
        CameraFrame(0.0, fr.rgb, depth=fr.depth)
        for fr in (
            render_frame(sim.world, model, p, rng, depth_noise_k=1.6e-3, colour_noise=3.0) for p in poses
        )
    ]
    tex = texture_from_frames(frames, poses, model, CFG)
    assert tex.coloured().sum() > 5000
    assert _within_one_cell(tex) >= 0.95
    # the same frames read with the default mount land elsewhere
    assert _within_one_cell(texture_from_frames(frames, poses, MODEL, CFG)) < 0.5


def test_wrong_poses_fail_the_bar(sim: SimResult) -> None:
    """The measure detects a broken chain: a 3 degree yaw error on every pose fails the 95 % bar."""
    frames = _frames(sim, stereo=False, noisy=False)
    poses = sim.truth.poses[::STEP].copy()
    poses[:, 2] += np.deg2rad(3.0)
    assert _within_one_cell(texture_from_frames(frames, poses, MODEL, CFG)) < 0.9


def test_floor_threshold_rejects_walls(sim: SimResult) -> None:
    frames = _frames(sim, stereo=False, noisy=False)
    poses = sim.truth.poses[::STEP]
    loose = TextureConfig(floor_height=2.0)
    tex = texture_from_frames(frames, poses, MODEL, loose)
    wall_cells = np.mean(tex.mean_colour()[tex.coloured()][:, 2] > 0.5 * (200 + WALL_BLUE))
    assert wall_cells > 0.05  # without the threshold, walls paint their cells


def test_stereo_noise_gate_drops_far_pixels(sim: SimResult) -> None:
    """Far stereo pixels (depth std ~ z^2) are dropped; RGB-D pixels at the same range are kept."""
    fr = _frames(sim, stereo=True, noisy=True)[3]
    z, std = frame_depth(MODEL, fr, CFG)  # type: ignore[misc]
    gate = CFG.max_position_std_cells * CFG.resolution
    ok = np.isfinite(z)
    assert np.nanmax(std[ok]) > gate  # some pixels would be too uncertain
    rgbd = frame_depth(MODEL, CameraFrame(0.0, fr.rgb, depth=z), CFG)
    assert rgbd is not None and np.nanmax(rgbd[1][ok & (z < CFG.max_depth)]) < gate


def test_texture_grows_and_writes_png(sim: SimResult, tmp_path: object) -> None:
    from pathlib import Path

    from PIL import Image

    tex = TextureMap.empty(0.05)
    tex.add(np.array([[0.02, 0.02]]), np.array([[10, 20, 30]]))
    tex.add(np.array([[5.01, -3.02], [0.03, 0.04]]), np.array([[200, 100, 0], [30, 20, 10]]))
    c = tex.spec.world_to_cell(np.array([[0.02, 0.02], [5.01, -3.02]]))
    m = tex.mean_colour()
    assert np.allclose(m[c[0, 1], c[0, 0]], [20, 20, 20])
    assert np.allclose(m[c[1, 1], c[1, 0]], [200, 100, 0])
    assert int(tex.count.sum()) == 3
    path = Path(str(tmp_path)) / "texture.png"
    write_texture_png(path, tex)
    img = np.asarray(Image.open(path))
    assert img.shape == (*tex.spec.shape, 3)
    assert tuple(img[tex.spec.height - 1 - c[1, 1], c[1, 0]]) == (200, 100, 0)


def test_stereo_from_image_pairs(sim: SimResult) -> None:
    """Seed 002's full stereo path: left + right images, block matching, depth from disparity."""
    rng = np.random.default_rng(11)
    right = MODEL.right_camera()
    poses = sim.truth.poses[::STEP]
    frames = []
    for p in poses:
        left = render_frame(sim.world, MODEL, p, rng, colour_noise=3.0)
        r = render_frame(sim.world, right, p, rng, colour_noise=3.0)
        frames.append(CameraFrame(0.0, left.rgb, rgb_right=r.rgb))
    tex = texture_from_frames(frames, poses, MODEL, CFG)
    n = int(tex.coloured().sum())
    frac = _within_one_cell(tex)
    print(f"stereo pairs: {n} coloured cells, {100 * frac:.2f} % within one cell")
    assert n > 1000  # 160-px images: the noise gate keeps matched pixels within 1.8 m
    assert frac >= 0.95
