"""Every camera: pixel -> metre -> pixel round trips, fits, files, specs, and rectification to the top view."""

from __future__ import annotations

import math

import numpy as np
import pytest

from impedance_diffusion.errors import ConfigError, ImpedanceDiffusionError, InputError
from impedance_diffusion.planning.scenario_planning import floor_occupancy, scenario_camera
from impedance_diffusion.world.cameras import (
    CalibratedCamera,
    HomographyCamera,
    OrthoTopCamera,
    PinholeCeilingCamera,
    look_down_rotation,
    parse_camera_spec,
    pixel_grid,
)
from impedance_diffusion.world.rectify import rectify_to_topview, topview_camera
from impedance_diffusion.world.render import render_topview
from impedance_diffusion.world.scenario import Arena, Obstacle, Scenario

RNG = np.random.default_rng(7)
FLOOR_POINTS_M = RNG.uniform(0.2, 3.3, size=(300, 2))
LAB_INTRINSICS = dict(fx=1360.0, fy=1355.0, cx=962.3, cy=537.8, width_px=1920, height_px=1080)
LAB_DISTORTION = dict(k1=-0.21, k2=0.05, p1=0.0012, p2=-0.0008, k3=-0.004)


def _tilted_rotation(tilt_deg: float, yaw_deg: float) -> np.ndarray:
    """Look-down rotation tilted about the camera's x axis."""
    a = math.radians(tilt_deg)
    tilt = np.array([[1, 0, 0], [0, math.cos(a), -math.sin(a)], [0, math.sin(a), math.cos(a)]])
    return look_down_rotation(yaw_deg) @ tilt


def lab_camera(**overrides) -> CalibratedCamera:
    kwargs = dict(
        **LAB_INTRINSICS,
        **LAB_DISTORTION,
        rotation=tuple(map(tuple, _tilted_rotation(6.0, 3.0))),
        position_m=(1.80, 1.60, 4.4),
    )
    kwargs.update(overrides)
    return CalibratedCamera(**kwargs)


def cameras() -> dict:
    pinhole = PinholeCeilingCamera(4.4, 78.0, 1920, 1080, (1.75, 1.75), yaw_deg=4.0)
    marks_m = np.array([[0.0, 0.0], [3.5, 0.0], [3.5, 3.5], [0.0, 3.5]])
    return {
        "ortho": OrthoTopCamera(4.0, 3.6, 200, 180, origin_m=(-0.25, -0.05)),
        "pinhole": pinhole,
        "homography": HomographyCamera.from_correspondences(
            pinhole.metres_to_pixels(marks_m), marks_m, 1920, 1080
        ),
        "calib": lab_camera(),
    }


@pytest.mark.parametrize("name", ["ortho", "pinhole", "homography", "calib"])
def test_round_trips_within_a_micro_pixel_and_a_micro_metre(name):
    camera = cameras()[name]
    pixels = camera.metres_to_pixels(FLOOR_POINTS_M)
    assert np.isfinite(pixels).all()
    assert np.max(np.abs(camera.pixels_to_metres(pixels) - FLOOR_POINTS_M)) < 1e-6
    grid = pixel_grid(camera.width_px, camera.height_px)[:: max(1, camera.width_px * camera.height_px // 997)]
    floor = camera.pixels_to_metres(grid)
    assert np.isfinite(floor).all()
    assert np.max(np.abs(camera.metres_to_pixels(floor) - grid)) < 1e-6


def test_calibrated_camera_without_distortion_is_the_pinhole_ceiling_camera():
    pinhole = PinholeCeilingCamera(4.4, 78.0, 1920, 1080, (1.75, 1.75), yaw_deg=10.0)
    f = pinhole.focal_px
    cu, cv = pinhole.principal_point_px
    calib = CalibratedCamera(
        fx=f, fy=f, cx=cu, cy=cv, width_px=1920, height_px=1080,
        rotation=tuple(map(tuple, look_down_rotation(10.0))), position_m=(1.75, 1.75, 4.4),
    )  # fmt: skip
    assert np.allclose(
        calib.metres_to_pixels(FLOOR_POINTS_M), pinhole.metres_to_pixels(FLOOR_POINTS_M), atol=1e-9
    )


def test_distortion_follows_the_opencv_model_at_a_known_point():
    camera = lab_camera(rotation=tuple(map(tuple, look_down_rotation(0.0))), position_m=(0.0, 0.0, 4.0))
    x, y = 0.3, -0.2  # normalised camera coordinates of floor point (1.2, 0.8): x right, y down in the image
    r2 = x * x + y * y
    k = LAB_DISTORTION
    radial = 1 + k["k1"] * r2 + k["k2"] * r2**2 + k["k3"] * r2**3
    xd = x * radial + 2 * k["p1"] * x * y + k["p2"] * (r2 + 2 * x * x)
    yd = y * radial + k["p1"] * (r2 + 2 * y * y) + 2 * k["p2"] * x * y
    expected = [
        LAB_INTRINSICS["fx"] * xd + LAB_INTRINSICS["cx"],
        LAB_INTRINSICS["fy"] * yd + LAB_INTRINSICS["cy"],
    ]
    assert camera.metres_to_pixels(np.array([[1.2, 0.8]]))[0] == pytest.approx(expected, abs=1e-9)


def test_opencv_extrinsics_give_the_same_camera_as_the_pose():
    from scipy.spatial.transform import Rotation

    pose = lab_camera()
    r_wc = np.asarray(pose.rotation)
    rvec = Rotation.from_matrix(r_wc.T).as_rotvec()
    tvec = -r_wc.T @ np.asarray(pose.position_m)
    other = CalibratedCamera.from_opencv_extrinsics(rvec, tvec, **LAB_INTRINSICS, **LAB_DISTORTION)
    assert np.allclose(
        other.metres_to_pixels(FLOOR_POINTS_M), pose.metres_to_pixels(FLOOR_POINTS_M), atol=1e-6
    )


def test_calibrated_camera_validates_its_pose():
    with pytest.raises(ConfigError, match="rotation"):
        lab_camera(rotation=((1, 0, 0), (0, 1, 0), (0, 0, 1)))  # looking up
    with pytest.raises(ConfigError, match="rotation matrix"):
        lab_camera(rotation=((2, 0, 0), (0, -1, 0), (0, 0, -1)))
    with pytest.raises(ConfigError, match="position_m"):
        lab_camera(position_m=(1.0, 1.0, -0.5))


def test_homography_from_four_and_from_eight_noisy_pairs():
    pinhole = PinholeCeilingCamera(4.4, 78.0, 1920, 1080, (1.75, 1.75))
    four_m = np.array([[0.3, 0.4], [3.2, 0.3], [3.3, 3.1], [0.2, 3.2]])
    exact = HomographyCamera.from_correspondences(pinhole.metres_to_pixels(four_m), four_m, 1920, 1080)
    assert np.allclose(
        exact.metres_to_pixels(FLOOR_POINTS_M), pinhole.metres_to_pixels(FLOOR_POINTS_M), atol=1e-6
    )
    eight_m = np.vstack([four_m, [[1.75, 0.2], [3.3, 1.75], [1.75, 3.3], [0.2, 1.75]]])
    noisy_px = pinhole.metres_to_pixels(eight_m) + np.random.default_rng(3).normal(0.0, 0.7, (8, 2))
    fitted = HomographyCamera.from_correspondences(noisy_px, eight_m, 1920, 1080)
    error_px = np.linalg.norm(
        fitted.metres_to_pixels(FLOOR_POINTS_M) - pinhole.metres_to_pixels(FLOOR_POINTS_M), axis=1
    )
    error_m = np.linalg.norm(
        fitted.pixels_to_metres(pinhole.metres_to_pixels(FLOOR_POINTS_M)) - FLOOR_POINTS_M, axis=1
    )
    assert error_px.max() < 1.5 and error_m.max() < 0.005  # 0.7 px noise; 1 px is about 3 mm here
    assert error_px.max() > 1e-3  # a least-squares fit of noisy pairs, not an exact one


def test_folding_and_degenerate_homographies_are_refused():
    pinhole = PinholeCeilingCamera(4.4, 78.0, 640, 360, (1.75, 1.75))
    marks_m = np.array([[0.5, 0.5], [3.0, 0.5], [3.0, 3.0], [0.5, 2.8]])
    marks_px = pinhole.metres_to_pixels(marks_m)
    with pytest.raises(InputError, match="fold"):
        HomographyCamera.from_correspondences(marks_px[[1, 0, 2, 3]], marks_m, 640, 360)  # two marks swapped
    with pytest.raises(InputError, match="degenerate"):
        three_in_a_row = np.array([[0.5, 0.5], [1.5, 0.5], [2.5, 0.5], [1.0, 3.0]])
        HomographyCamera.from_correspondences(
            pinhole.metres_to_pixels(three_in_a_row), three_in_a_row, 640, 360
        )
    horizon = np.linalg.inv(np.array([[1.0, 0, 0], [0, 1, 0], [-0.004, 0, 1]]))  # w = 0 at u = 250 px
    with pytest.raises(InputError, match="horizon"):
        HomographyCamera(tuple(map(tuple, horizon)), 640, 360).check_no_fold()
    with pytest.raises(InputError, match="do not fit one plane"):
        scrambled = pinhole.metres_to_pixels(np.vstack([marks_m, [[1.75, 1.75]]]))
        scrambled[4] += (150.0, -90.0)  # one pair far off the plane the other four define
        HomographyCamera.from_correspondences(scrambled, np.vstack([marks_m, [[1.75, 1.75]]]), 640, 360)


def _write(tmp_path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_camera_files_and_specs(tmp_path):
    pinhole = PinholeCeilingCamera(4.4, 78.0, 1920, 1080, (1.75, 1.75))
    marks_m = [[0.0, 0.0], [3.5, 0.0], [3.5, 3.5], [0.0, 3.5]]
    pairs = "\n".join(
        f"  - {{pixel: [{u:.6f}, {v:.6f}], floor_m: [{x}, {y}]}}"
        for (u, v), (x, y) in zip(pinhole.metres_to_pixels(np.array(marks_m)), marks_m, strict=True)
    )
    homography = _write(tmp_path, "h.yaml", f"image_size_px: [1920, 1080]\npairs:\n{pairs}\n")
    camera, arena = parse_camera_spec(f"homography:{homography}", 1920, 1080)
    assert arena == (3.5, 3.5)
    assert np.allclose(
        camera.metres_to_pixels(FLOOR_POINTS_M), pinhole.metres_to_pixels(FLOOR_POINTS_M), atol=1e-4
    )
    with pytest.raises(InputError, match="1920 x 1080"):
        parse_camera_spec(f"homography:{homography}", 1280, 720)

    calib = _write(
        tmp_path,
        "c.yaml",
        "fx: 1360.0\nfy: 1355.0\ncx: 962.3\ncy: 537.8\ndistortion: [-0.21, 0.05, 0.0012, -0.0008, -0.004]\n"
        "pose: {position_m: [1.75, 1.75, 4.4], yaw_deg: 0}\narena_m: [3.5, 3.5]\n",
    )
    camera, arena = parse_camera_spec(f"calib:{calib}", 1920, 1080)
    assert isinstance(camera, CalibratedCamera) and arena == (3.5, 3.5) and camera.k1 == -0.21
    assert camera.pixels_to_metres(np.array([[962.3, 537.8]]))[0] == pytest.approx([1.75, 1.75])

    camera, arena = parse_camera_spec("pinhole:4.4,78", 1920, 1080)
    assert arena == pytest.approx(camera.floor_footprint_m()) and camera.centre_m == pytest.approx(
        np.divide(arena, 2)
    )
    camera, arena = parse_camera_spec("pinhole:4.4,78", 1920, 1080, (3.5, 3.5))
    assert camera.centre_m == (1.75, 1.75) and arena == (3.5, 3.5)
    camera, arena = parse_camera_spec("ortho:4,3", 400, 300)
    assert isinstance(camera, OrthoTopCamera) and arena == (4.0, 3.0)


@pytest.mark.parametrize(
    ("spec", "match"),
    [
        ("spherical:1,2", "unknown camera kind"),
        ("ortho", "expected"),
        ("pinhole:4.4", "HEIGHT_M,FOV_DEG"),
        ("pinhole:nan,78", "height_m"),
        ("pinhole:4.4,200", "diagonal_fov_deg"),
        ("pinhole:1,1E-322", "diagonal_fov_deg"),  # a field of view so narrow the focal length overflows
        ("fisheye:1,1e-322", "fov_deg"),
        ("ortho:-1,2", "arena_width_m"),
        ("homography:/nonexistent/h.yaml", "file not found"),
        ("calib:/nonexistent/c.yaml", "file not found"),
        ("fisheye:\x00", "NUL byte"),  # os.stat raises ValueError on it
        ("homography:a\x00b.yaml", "NUL byte"),
    ],
)
def test_bad_specs_are_one_line(spec, match):
    with pytest.raises(ImpedanceDiffusionError, match=match) as info:
        parse_camera_spec(spec, 640, 480)
    assert "\n" not in str(info.value)


def test_bad_camera_files_are_one_line_naming_the_file(tmp_path):
    no_arena = _write(
        tmp_path, "c.yaml", "fx: 1\nfy: 1\ncx: 0\ncy: 0\npose: {position_m: [0, 0, 3], yaw_deg: 0}\n"
    )
    typo = _write(tmp_path, "t.yaml", "fx: 1\nfy: 1\ncx: 0\ncy: 0\nposs: {}\n")
    short = _write(tmp_path, "s.yaml", "pairs:\n  - {pixel: [0, 0], floor_m: [0, 0]}\n")
    for spec, match in (
        (f"calib:{no_arena}", "--arena"),
        (f"calib:{typo}", "unknown key"),
        (f"homography:{short}", "at least 4"),
    ):
        with pytest.raises(ImpedanceDiffusionError, match=match) as info:
            parse_camera_spec(spec, 640, 480)
        assert "\n" not in str(info.value) and str(tmp_path) in str(info.value)


def _scenario() -> Scenario:
    obstacles = (
        Obstacle("pole", "cylinder", 1.0, 1.4, radius_m=0.12, height_m=2.0),
        Obstacle("person", "human", 2.0, 2.3, radius_m=0.25, height_m=1.75),
        Obstacle("trolley", "trolley", 2.5, 1.0, yaw_rad=0.4, length_m=0.8, width_m=0.5, height_m=1.0),
    )
    return Scenario("rect", Arena(3.5, 3.5), obstacles, (0.5, 1.75), (3.0, 1.75))


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


@pytest.mark.parametrize("name", ["pinhole", "calib"])
def test_rectified_views_match_the_orthographic_render(name):
    scenario = _scenario()
    if name == "pinhole":
        camera = PinholeCeilingCamera(4.4, 78.0, 640, 360, (1.75, 1.75))
    else:
        camera = lab_camera(  # a wider lens, barrel distortion, tilted 3 deg: sees the arena with a margin
            fx=360.0, fy=358.0, cx=321.0, cy=179.0, width_px=640, height_px=360, k1=-0.1, k2=0.01,
            rotation=tuple(map(tuple, _tilted_rotation(3.0, 2.0))), position_m=(1.75, 1.75, 4.4),
        )  # fmt: skip
    view = rectify_to_topview(render_topview(scenario, camera), camera, (3.5, 3.5), 96)
    reference = render_topview(scenario, scenario_camera(scenario, 96))
    assert view.image.shape == (96, 96, 3) and view.missing_fraction < 0.01
    assert _iou(floor_occupancy(view.image, 24), floor_occupancy(reference, 24)) > 0.9


def test_rectification_keeps_the_aspect_and_pads_with_floor():
    wide = Scenario(
        "wide", Arena(4.0, 2.0), (Obstacle("pole", "cylinder", 2.0, 1.0, radius_m=0.3),), (0.5, 1), (3.5, 1)
    )
    source = OrthoTopCamera(4.0, 2.0, 400, 200)
    view = rectify_to_topview(render_topview(wide, source), source, (4.0, 2.0), 64)
    assert view.camera.metres_per_pixel == pytest.approx(
        (4.0 / 64, 4.0 / 64)
    )  # square pixels, never stretched
    assert view.camera.metres_to_pixels(np.array([[2.0, 1.0]]))[0] == pytest.approx([31.5, 31.5])
    assert (view.image[:14] == view.floor_rgb).all() and (view.image[-14:] == view.floor_rgb).all()  # padding
    pole = floor_occupancy(view.image, 24)
    assert 0.8 < pole.sum() * (4.0 / 64) ** 2 / (math.pi * 0.3**2) < 1.25  # a disc, not an ellipse
    assert topview_camera((3.5, 3.5), 40) == scenario_camera(_scenario(), 40)


def test_a_camera_that_misses_the_arena_is_one_line():
    camera = PinholeCeilingCamera(2.0, 78.0, 640, 360, (1.75, 1.75))  # 2 m up: sees about 2.8 x 1.6 m
    image = np.full((360, 640, 3), 200, dtype=np.uint8)
    with pytest.raises(InputError, match=r"misses \d+\.\d% of the 3.5 x 3.5 m arena") as info:
        rectify_to_topview(image, camera, (3.5, 3.5), 64)
    assert "\n" not in str(info.value)
    with pytest.raises(InputError, match="640 x 360"):
        rectify_to_topview(np.zeros((10, 10, 3), np.uint8), camera, (3.5, 3.5), 64)
