"""The FPV camera, the ray-casting renderer and the FPV samples: geometry, occlusion, labels, determinism."""

from __future__ import annotations

import hashlib
import json
import math
import shutil

import numpy as np
import pytest

from impedance_diffusion.cli.main import main
from impedance_diffusion.data.fpv_sample import FPVSampleConfig, make_fpv_sample, visible_path_run
from impedance_diffusion.data.shards import ShardReader
from impedance_diffusion.errors import ConfigError
from impedance_diffusion.world.camera import pixel_grid
from impedance_diffusion.world.fpv_camera import FPVCamera
from impedance_diffusion.world.fpv_render import (
    FLOOR_ID,
    SOLID_ID0,
    FPVRenderConfig,
    FPVScene,
    render_fpv,
)
from impedance_diffusion.world.scenario import Arena, Obstacle, Scenario

SIDE = 65  # odd, so the centre column is a pixel column


def _scene(cylinder_height_m: float = 1.5) -> Scenario:
    cylinder = Obstacle("c", "cylinder", 2.5, 2.0, radius_m=0.1, height_m=cylinder_height_m)
    return Scenario("t", Arena(4.0, 4.0, 1.0), (cylinder,), (0.5, 2.0), (3.5, 2.0))


def _camera(**kwargs) -> FPVCamera:
    return FPVCamera((0.5, 2.0, 1.0), 0.0, width_px=SIDE, height_px=SIDE, **kwargs)


def test_cylinder_straight_ahead_covers_the_centre_column_up_to_its_height():
    camera = _camera()
    view = render_fpv(_scene(), camera, config=FPVRenderConfig(supersample=1))
    centre = SIDE // 2
    (_, v_top), (_, v_bottom) = camera.world_to_pixels(np.array([[2.4, 2.0, 1.5], [2.4, 2.0, 0.0]]))[0]
    rows = np.arange(SIDE)
    column = view.surface_id[:, centre]
    assert 2 < v_top < v_bottom < SIDE - 2
    assert (column[(rows > v_top + 0.5) & (rows < v_bottom - 0.5)] == SOLID_ID0).all()
    assert not (column[rows < v_top - 0.5] == SOLID_ID0).any()
    assert (column[rows > v_bottom + 0.5] == FLOOR_ID).all()
    assert not (view.surface_id[:, 3] == SOLID_ID0).any()  # far left: only room and floor
    # a taller cylinder reaches higher in the image, geometrically
    tall = render_fpv(_scene(2.5), camera, config=FPVRenderConfig(supersample=1)).surface_id[:, centre]
    assert np.flatnonzero(tall == SOLID_ID0).min() < np.flatnonzero(column == SOLID_ID0).min()


def test_floor_back_projection_round_trips():
    camera = FPVCamera((1.2, 0.7, 1.0), 0.8, pitch_down_deg=25.0, hfov_deg=90.0, width_px=64, height_px=64)
    rng = np.random.default_rng(0)
    uv = rng.uniform([-0.5, 40.0], [63.5, 63.5], size=(200, 2))  # rows well below the horizon
    floor = camera.pixels_to_metres(uv)
    assert np.isfinite(floor).all()
    np.testing.assert_allclose(camera.metres_to_pixels(floor), uv, atol=1e-6)
    np.testing.assert_allclose(camera.pixels_to_metres(camera.metres_to_pixels(floor)), floor, atol=1e-6)
    hom = camera.floor_homography()
    h = np.hstack([uv, np.ones((len(uv), 1))]) @ hom.T
    np.testing.assert_allclose(h[:, :2] / h[:, 2:], floor, atol=1e-6)
    # the back-projection is X = C - (C_z / d_z) d: on the floor, along the pixel's ray
    d = camera.pixel_rays(uv)
    x = np.asarray(camera.position_m) - (camera.position_m[2] / d[:, 2:]) * d
    np.testing.assert_allclose(x[:, :2], floor, atol=1e-9)


def test_rays_above_the_horizon_have_no_floor_point():
    camera = FPVCamera((1.0, 1.0, 1.0), 0.0, pitch_down_deg=25.0, width_px=64, height_px=64)
    floor = camera.pixels_to_metres(pixel_grid(64, 64)).reshape(64, 64, 2)
    horizon_v = camera.principal_point_px[1] - camera.focal_px * math.tan(math.radians(25.0))
    rows = np.arange(64)
    assert np.isnan(floor[rows < horizon_v - 0.5]).all()
    assert np.isfinite(floor[rows > horizon_v + 0.5]).all()
    assert np.isnan(camera.metres_to_pixels(np.array([[0.0, 1.0]]))).all()  # behind the camera


def test_depth_and_floor_mask_agree_with_the_camera():
    camera = _camera()
    view = render_fpv(_scene(), camera)
    floor = camera.pixels_to_metres(pixel_grid(SIDE, SIDE))
    dist = np.linalg.norm(
        np.hstack([floor, np.zeros((len(floor), 1))]) - np.asarray(camera.position_m), axis=1
    )
    mask = view.floor_mask.ravel()
    np.testing.assert_allclose(view.depth_m.ravel()[mask], dist[mask], rtol=1e-9)
    # occluded floor (behind the cylinder) is not in the mask, and something nearer is seen there
    hidden = np.isfinite(dist) & ~mask & (view.surface_id.ravel() == SOLID_ID0)
    assert hidden.sum() > 20
    assert (view.depth_m.ravel()[hidden] < dist[hidden]).all()
    assert view.image.shape == (SIDE, SIDE, 3) and view.image.dtype == np.uint8


def test_visible_path_is_cut_at_the_occluder_and_back_projects_to_itself():
    camera = _camera()
    scene = FPVScene(_scene())
    path = np.array([[0.5, 2.0], [3.5, 2.0]])  # straight through the cylinder's line of sight
    run_m, run_px, reaches_end = visible_path_run(camera, scene, path, 0.02)
    assert not reaches_end
    assert 0.8 < run_m[0, 0] < 1.0  # starts where the floor enters the view (below: the drone's own floor)
    assert 2.3 < run_m[-1, 0] <= 2.4 + 1e-9  # cut at the cylinder, which hides the floor behind it
    np.testing.assert_allclose(camera.pixels_to_metres(run_px), run_m, atol=1e-6)
    side = np.array([[0.5, 2.0], [2.0, 2.6]])  # a path off to the side stays visible to its end
    _, _, side_end = visible_path_run(camera, scene, side, 0.02)
    assert side_end


def test_fpv_sample_label_structure():
    config = FPVSampleConfig()
    r = config.resolution_px
    for seed in range(4):
        sample = make_fpv_sample(np.random.default_rng(seed), config)
        np.testing.assert_array_equal(sample.start_px, [(r - 1) / 2, r - 1])
        row, col = np.unravel_index(np.argmax(sample.target[0]), (r, r))
        assert row == r - 1 and col in (31, 32)
        np.testing.assert_allclose(sample.goal_px, sample.path_px[-1])
        goal_row, goal_col = np.unravel_index(np.argmax(sample.target[1]), (r, r))
        assert abs(goal_col - sample.goal_px[0]) <= 0.5 and abs(goal_row - sample.goal_px[1]) <= 0.5
        visible = np.unique(np.rint(sample.path_px[1:]), axis=0)
        assert len(visible) >= config.min_visible_path_px
        assert ((sample.path_px >= -0.5) & (sample.path_px < r - 0.5)).all()
        if sample.goal_visible:
            np.testing.assert_allclose(
                sample.camera.pixels_to_metres(sample.goal_px[None])[0], sample.scenario.goal_m, atol=1e-6
            )
        assert sample.scenario.start_m == pytest.approx(tuple(sample.world_path_m[0]))
        assert sample.occupancy[~sample.floor_mask].all()


def test_fpv_samples_are_deterministic():
    a, b = (make_fpv_sample(np.random.default_rng(11)) for _ in range(2))
    c = make_fpv_sample(np.random.default_rng(12))
    assert a.image.tobytes() == b.image.tobytes() and a.target.tobytes() == b.target.tobytes()
    assert a.image.tobytes() != c.image.tobytes()


def test_config_validation_names_the_field():
    with pytest.raises(ConfigError, match="pitch_down_deg"):
        FPVCamera((0.0, 0.0, 1.0), pitch_down_deg=95.0)
    with pytest.raises(ConfigError, match="position_m"):
        FPVCamera((0.0, 0.0, -1.0))
    with pytest.raises(ConfigError, match="supersample"):
        FPVRenderConfig(supersample=0)
    with pytest.raises(ConfigError, match="advance_max"):
        FPVSampleConfig(advance_max=1.5)


def _digest(folder) -> str:
    files = sorted(p for p in folder.rglob("*.npy"))
    return hashlib.sha256(b"".join(p.read_bytes() for p in files)).hexdigest()


def test_data_generate_fpv_tiny_run_and_resume(tmp_path, capsys):
    out = tmp_path / "fpv"
    args = ["data", "generate", "--kind", "fpv", "--split", "val", "--n", "4", "--shard-size", "2"]
    args += ["--out", str(out), "--workers", "1"]
    assert main(args) == 0
    manifest = json.loads((out / "val" / "manifest.json").read_text())
    assert manifest["kind"] == "fpv" and manifest["num_samples"] == 4
    reader = ShardReader(out / "val")
    assert len(reader) == 4 and reader[0]["images"].shape == (64, 64, 3)
    assert "fpv camera at" in reader.scene(0)["scenario"]["description"]
    before = _digest(out / "val")
    shutil.rmtree(out / "val" / "shard_00001")
    (out / "val" / "manifest.json").unlink()
    assert main(args) == 0
    assert _digest(out / "val") == before
    capsys.readouterr()
