"""Cameras from the command line and from files: ``ortho:``, ``pinhole:``, ``homography:`` and ``calib:``.

A spec names the camera that took an image; the image gives the pixel size. Each spec also says what floor
extent (the arena, ``[0, W] x [0, H]`` metres) it knows of, when none is given explicitly:

- ``ortho:W,H``: an orthographic top view covering ``W x H`` metres; the arena is that coverage.
- ``pinhole:HEIGHT_M,FOV_DEG``: a ceiling camera looking straight down from ``HEIGHT_M`` with a diagonal
  field of view of ``FOV_DEG``, centred over the arena; without an explicit arena, the arena is its floor
  footprint.
- ``fisheye:HEIGHT_M,FOV_DEG``: an ideal equidistant fisheye looking straight down from ``HEIGHT_M``, its
  ``FOV_DEG`` spanning the image's shorter side, centred over the arena; without an explicit arena, the arena
  is the square inscribed in the floor disc it sees up to 75 degrees off the axis.
- ``fisheye:FILE.yaml`` (or ``.json``): an OpenCV fisheye calibration (``K``, ``D`` = k1..k4 as
  ``cv2.fisheye.calibrate`` gives them and ``cv2.FileStorage`` writes them) and the camera's pose as for
  ``calib:``; the arena is the file's ``arena_m`` (required unless given explicitly).
- ``homography:FILE.yaml``: four or more ``pixel`` <-> ``floor_m`` pairs; the arena is the file's ``arena_m``
  or else ``[0, max x] x [0, max y]`` of the marks.
- ``calib:FILE.yaml``: OpenCV-style intrinsics ``fx, fy, cx, cy``, ``distortion: [k1, k2, p1, p2, k3]`` and the
  camera's pose in the arena (``pose: {position_m, rotation | yaw_deg}`` or OpenCV's ``extrinsics: {rvec,
  tvec}``); the arena is the file's ``arena_m`` (required unless given explicitly).

Both files may carry ``image_size_px: [W, H]``, checked against the image.

Every camera is then checked against its arena: one that sees it under
:data:`~impedance_diffusion.world.cameras.resolution.MIN_GROUND_PX_PER_M` pixels per metre, or an arena side
outside [0.5, 1000] m, is refused (:mod:`impedance_diffusion.world.cameras.resolution`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from impedance_diffusion.errors import ConfigError, ImpedanceDiffusionError, InputError, short_repr
from impedance_diffusion.world.cameras.base import Camera
from impedance_diffusion.world.cameras.calibrated import CalibratedCamera, look_down_rotation
from impedance_diffusion.world.cameras.fisheye import FisheyeCamera
from impedance_diffusion.world.cameras.homography import HomographyCamera
from impedance_diffusion.world.cameras.planar import OrthoTopCamera, PinholeCeilingCamera
from impedance_diffusion.world.cameras.resolution import check_arena_size, check_ground_resolution

CAMERA_SPEC_HELP = (
    "'ortho:W_M,H_M', 'pinhole:HEIGHT_M,FOV_DEG', 'fisheye:HEIGHT_M,FOV_DEG', 'fisheye:FILE.yaml', "
    "'homography:FILE.yaml' or 'calib:FILE.yaml'"
)
#: Largest camera file accepted, bytes.
MAX_CAMERA_FILE_BYTES = 1 << 20

HOMOGRAPHY_KEYS = ("pairs", "arena_m", "image_size_px")
CALIB_KEYS = (
    "fx",
    "fy",
    "cx",
    "cy",
    "distortion",
    "pose",
    "extrinsics",
    "arena_m",
    "image_size_px",
    "plane_z_m",
)


def _numbers(source: str, name: str, value: Any, count: int) -> tuple[float, ...]:
    if isinstance(value, str) or not hasattr(value, "__len__") or len(value) != count:
        raise ConfigError(f"{source}: field '{name}' = {short_repr(value)}: expected {count} numbers")
    out = []
    for item in value:
        if isinstance(item, bool) or not isinstance(item, int | float) or not math.isfinite(item):
            raise ConfigError(
                f"{source}: field '{name}' = {short_repr(value)}: expected {count} finite numbers"
            )
        out.append(float(item))
    return tuple(out)


def _number(source: str, name: str, value: Any) -> float:
    return _numbers(source, name, [value], 1)[0]


def check_arena_m(source: str, arena_m: Any) -> tuple[float, float]:
    """``(width_m, height_m)`` of an arena: two finite numbers > 0 (one-line :class:`ConfigError`)."""
    width_m, height_m = _numbers(source, "arena_m", arena_m, 2)
    if not (width_m > 0 and height_m > 0):
        raise ConfigError(f"{source}: field 'arena_m' = {short_repr(arena_m)}: must be two numbers > 0")
    return width_m, height_m


def _check_keys(source: str, data: dict, allowed: tuple[str, ...], required: tuple[str, ...]) -> None:
    for key in data:
        if key not in allowed:
            raise ConfigError(
                f"{source}: unknown key {short_repr(key)} (expected one of {', '.join(allowed)})"
            )
    for key in required:
        if key not in data:
            raise ConfigError(f"{source}: missing key '{key}'")


def _check_image_size(source: str, data: dict, width_px: int, height_px: int) -> None:
    if "image_size_px" in data:
        size = _numbers(source, "image_size_px", data["image_size_px"], 2)
        if size != (float(width_px), float(height_px)):
            raise InputError(
                f"{source}: made for {size[0]:g} x {size[1]:g} px images, "
                f"the image is {width_px} x {height_px} px"
            )


def _read_file(path: str, what: str) -> dict:
    from impedance_diffusion.yaml_io import read_yaml

    return read_yaml(path, what=what, max_bytes=MAX_CAMERA_FILE_BYTES)


def load_homography_camera(
    path: str | Path, width_px: int, height_px: int
) -> tuple[HomographyCamera, tuple[float, float]]:
    """Fit a :class:`HomographyCamera` to a pairs file; returns it and the arena the file names or implies.

    Raises:
        ConfigError / InputError: one line naming the file (unreadable, bad keys or values, degenerate or
            folding fit).
    """
    source = str(path)
    data = _read_file(source, "homography file")
    _check_keys(source, data, HOMOGRAPHY_KEYS, ("pairs",))
    _check_image_size(source, data, width_px, height_px)
    pairs = data["pairs"]
    if not isinstance(pairs, list):
        raise ConfigError(f"{source}: field 'pairs': expected a list of {{pixel: [u, v], floor_m: [x, y]}}")
    points_px, points_m = [], []
    for i, pair in enumerate(pairs):
        if not isinstance(pair, dict) or set(pair) != {"pixel", "floor_m"}:
            raise ConfigError(
                f"{source}: field 'pairs[{i}]' = {short_repr(pair)}: expected {{pixel: [u, v], floor_m: [x, y]}}"
            )
        points_px.append(_numbers(source, f"pairs[{i}].pixel", pair["pixel"], 2))
        points_m.append(_numbers(source, f"pairs[{i}].floor_m", pair["floor_m"], 2))
    try:
        camera = HomographyCamera.from_correspondences(
            np.array(points_px), np.array(points_m), width_px, height_px
        )
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None
    if "arena_m" in data:
        arena = check_arena_m(source, data["arena_m"])
    else:
        marks = np.array(points_m)
        arena = (float(marks[:, 0].max()), float(marks[:, 1].max()))
        if not (arena[0] > 0 and arena[1] > 0):
            raise ConfigError(
                f"{source}: the floor marks give no arena [0, max x] x [0, max y]; add 'arena_m'"
            )
    return camera, arena


def load_calibrated_camera(
    path: str | Path, width_px: int, height_px: int
) -> tuple[CalibratedCamera, tuple[float, float] | None]:
    """Read a calibration file into a :class:`CalibratedCamera`; returns it and the file's ``arena_m`` (or None).

    Raises:
        ConfigError / InputError: one line naming the file.
    """
    source = str(path)
    data = _read_file(source, "calibration file")
    _check_keys(source, data, CALIB_KEYS, ("fx", "fy", "cx", "cy"))
    _check_image_size(source, data, width_px, height_px)
    intrinsics: dict[str, Any] = {k: _number(source, k, data[k]) for k in ("fx", "fy", "cx", "cy")}
    intrinsics.update(width_px=int(width_px), height_px=int(height_px))
    if "distortion" in data:
        values = data["distortion"]
        if isinstance(values, list) and len(values) in (4, 5):
            values = [*values, 0.0][:5]
        k1, k2, p1, p2, k3 = _numbers(source, "distortion", values, 5)
        intrinsics.update(k1=k1, k2=k2, p1=p1, p2=p2, k3=k3)
    if "plane_z_m" in data:
        intrinsics["plane_z_m"] = _number(source, "plane_z_m", data["plane_z_m"])
    try:
        rotation, position = _read_pose(source, data)
        camera = CalibratedCamera(rotation=rotation, position_m=position, **intrinsics)
    except ImpedanceDiffusionError as exc:
        text = str(exc)
        raise type(exc)(text if text.startswith(source) else f"{source}: {text}") from None
    arena = check_arena_m(source, data["arena_m"]) if "arena_m" in data else None
    return camera, arena


FISHEYE_KEYS = ("K", "D", "DIM", "image_size_px", "pose", "extrinsics", "arena_m", "plane_z_m")


def _matrix(source: str, name: str, value: Any, rows: int, cols: int) -> np.ndarray:
    """A ``rows x cols`` matrix given as nested lists, a flat list, or OpenCV's ``{rows, cols, dt, data}``."""
    if isinstance(value, dict):
        _check_keys(f"{source}: {name}", value, ("rows", "cols", "dt", "data"), ("data",))
        value = value["data"]
    flat = value
    if isinstance(value, list) and value and all(isinstance(row, list) for row in value):
        flat = [v for row in value for v in row]
    return np.array(_numbers(source, name, flat, rows * cols)).reshape(rows, cols)


def _read_pose(source: str, data: dict) -> tuple[tuple[tuple[float, ...], ...], tuple[float, ...]]:
    """The camera-to-arena rotation and the camera position of ``pose`` or OpenCV ``extrinsics``."""
    if ("pose" in data) == ("extrinsics" in data):
        raise ConfigError(f"{source}: give the camera's pose as exactly one of 'pose' or 'extrinsics'")
    if "pose" in data:
        pose = data["pose"]
        if not isinstance(pose, dict):
            raise ConfigError(
                f"{source}: field 'pose': expected a mapping {{position_m, rotation | yaw_deg}}"
            )
        _check_keys(f"{source}: pose", pose, ("position_m", "rotation", "yaw_deg"), ("position_m",))
        if ("rotation" in pose) == ("yaw_deg" in pose):
            raise ConfigError(f"{source}: field 'pose': give exactly one of 'rotation' or 'yaw_deg'")
        if "rotation" in pose:
            rotation = _matrix(source, "pose.rotation", pose["rotation"], 3, 3)
        else:
            rotation = look_down_rotation(_number(source, "pose.yaw_deg", pose["yaw_deg"]))
        position = np.array(_numbers(source, "pose.position_m", pose["position_m"], 3))
    else:
        from scipy.spatial.transform import Rotation

        ext = data["extrinsics"]
        if not isinstance(ext, dict):
            raise ConfigError(f"{source}: field 'extrinsics': expected a mapping {{rvec, tvec}}")
        _check_keys(f"{source}: extrinsics", ext, ("rvec", "tvec"), ("rvec", "tvec"))
        rvec = np.array(_numbers(source, "extrinsics.rvec", ext["rvec"], 3))
        tvec = np.array(_numbers(source, "extrinsics.tvec", ext["tvec"], 3))
        rotation = Rotation.from_rotvec(rvec).as_matrix().T
        position = -rotation @ tvec
    return tuple(map(tuple, rotation)), tuple(position)


def _read_opencv_file(path: str) -> dict:
    """A YAML/JSON file, accepting what ``cv2.FileStorage`` writes (``%YAML:1.0``, ``!!opencv-matrix``)."""
    from impedance_diffusion.yaml_io import parse_yaml, read_text_bounded

    text = read_text_bounded(path, max_bytes=MAX_CAMERA_FILE_BYTES, what="fisheye calibration file")
    lines = text.splitlines()
    if lines and lines[0].startswith("%YAML:"):
        lines = lines[1:]
    return parse_yaml("\n".join(lines).replace("!!opencv-matrix", ""), path)


def load_fisheye_camera(
    path: str | Path, width_px: int, height_px: int
) -> tuple[FisheyeCamera, tuple[float, float] | None]:
    """Read an OpenCV fisheye calibration (``K``, ``D``) and pose into a :class:`FisheyeCamera`.

    Returns:
        The camera and the file's ``arena_m`` (or None).

    Raises:
        ConfigError / InputError: one line naming the file.
    """
    source = str(path)
    data = _read_opencv_file(source)
    _check_keys(source, data, FISHEYE_KEYS, ("K", "D"))
    if "DIM" in data:
        data = dict(data)
        data.setdefault("image_size_px", data.pop("DIM"))
    _check_image_size(source, data, width_px, height_px)
    k = _matrix(source, "K", data["K"], 3, 3)
    if abs(k[0, 1]) > 1e-9 or np.abs(k[2] - [0.0, 0.0, 1.0]).max() > 1e-9:
        raise ConfigError(
            f"{source}: field 'K' = {short_repr(data['K'])}: expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]"
        )
    d = _matrix(source, "D", data["D"], 4, 1).ravel()
    rotation, position = _read_pose(source, data)
    extra = {"plane_z_m": _number(source, "plane_z_m", data["plane_z_m"])} if "plane_z_m" in data else {}
    try:
        camera = FisheyeCamera(
            k[0, 0], k[1, 1], k[0, 2], k[1, 2], int(width_px), int(height_px), rotation, position, *d, **extra
        )
    except ImpedanceDiffusionError as exc:
        raise type(exc)(f"{source}: {exc}") from None
    arena = check_arena_m(source, data["arena_m"]) if "arena_m" in data else None
    return camera, arena


def _fisheye(
    text: str, rest: str, width_px: int, height_px: int, arena_m
) -> tuple[Camera, tuple[float, float]]:
    """``fisheye:HEIGHT_M,FOV_DEG`` (centred over the arena) or ``fisheye:FILE``."""
    try:
        height_m, fov_deg = (float(v) for v in rest.split(","))
    except ValueError:
        camera, arena = load_fisheye_camera(rest, width_px, height_px)
        arena = arena_m or arena
        if arena is None:
            raise ConfigError(
                f"{rest}: the fisheye calibration file names no 'arena_m'; give --arena W_M,H_M"
            ) from None
        return camera, arena
    if not (math.isfinite(height_m) and math.isfinite(fov_deg)):
        raise ConfigError(
            f"--camera = {short_repr(text)}: expected 'fisheye:HEIGHT_M,FOV_DEG' (finite numbers)"
        )
    if arena_m is None:
        probe = FisheyeCamera.looking_down(height_m, fov_deg, width_px, height_px, (0.0, 0.0))
        side = math.sqrt(2.0) * probe.floor_disc_radius_m()
        arena_m = (side, side)
    camera = FisheyeCamera.looking_down(
        height_m, fov_deg, width_px, height_px, (arena_m[0] / 2, arena_m[1] / 2)
    )
    return camera, arena_m


def _two_numbers(text: str, rest: str, usage: str) -> tuple[float, float]:
    """Two comma-separated numbers; the camera that takes them checks their range (naming its field)."""
    try:
        a, b = (float(v) for v in rest.split(","))
    except ValueError:
        raise ConfigError(f"--camera = {short_repr(text)}: expected {usage}") from None
    return a, b


def parse_camera_spec(
    text: str, width_px: int, height_px: int, arena_m: tuple[float, float] | None = None
) -> tuple[Camera, tuple[float, float]]:
    """The camera a spec names for a ``width_px`` x ``height_px`` image, and the arena it sees.

    Args:
        text: the spec (see the module docstring).
        width_px, height_px: the image's size.
        arena_m: the arena ``(width_m, height_m)`` when known (``--arena``); None: the spec's own.

    Returns:
        ``(camera, (arena_width_m, arena_height_m))``.

    Raises:
        ConfigError: an unknown kind, malformed numbers, an unreadable or invalid file, a calibration file
            without an arena when none is given.
        InputError: a file whose pairs or calibration do not make a valid camera for this image; a camera
            that sees the arena under :data:`~impedance_diffusion.world.cameras.resolution.MIN_GROUND_PX_PER_M`
            (or none of it); an arena side outside
            [:data:`~impedance_diffusion.world.cameras.resolution.MIN_ARENA_SIDE_M`,
            :data:`~impedance_diffusion.world.cameras.resolution.MAX_ARENA_SIDE_M`].
    """
    if not isinstance(text, str):
        raise ConfigError(f"--camera = {short_repr(text)}: expected {CAMERA_SPEC_HELP}")
    kind, sep, rest = text.partition(":")
    if arena_m is not None:
        arena_m = check_arena_m("--arena", arena_m)
    if not sep or not rest:
        raise ConfigError(f"--camera = {short_repr(text)}: expected {CAMERA_SPEC_HELP}")
    camera, arena = _camera_and_arena(text, kind, rest, width_px, height_px, arena_m)
    name = f"{rest} ({kind} camera)" if kind in ("homography", "calib") else f"--camera {short_repr(text)}"
    check_ground_resolution(camera, arena, name)
    return camera, check_arena_size(name if arena_m is None else "--arena", arena)


def _camera_and_arena(
    text: str, kind: str, rest: str, width_px: int, height_px: int, arena_m: tuple[float, float] | None
) -> tuple[Camera, tuple[float, float]]:
    if kind == "ortho":
        w_m, h_m = _two_numbers(text, rest, "'ortho:W_M,H_M' (metres covered)")
        return OrthoTopCamera(w_m, h_m, width_px, height_px), arena_m or (w_m, h_m)
    if kind == "pinhole":
        height_m, fov_deg = _two_numbers(text, rest, "'pinhole:HEIGHT_M,FOV_DEG'")
        probe = PinholeCeilingCamera(height_m, fov_deg, width_px, height_px)
        arena = arena_m or probe.floor_footprint_m()
        return PinholeCeilingCamera(
            height_m, fov_deg, width_px, height_px, (arena[0] / 2, arena[1] / 2)
        ), arena
    if kind == "fisheye":
        return _fisheye(text, rest, width_px, height_px, arena_m)
    if kind == "homography":
        camera, arena = load_homography_camera(rest, width_px, height_px)
        return camera, arena_m or arena
    if kind == "calib":
        camera, calib_arena = load_calibrated_camera(rest, width_px, height_px)
        arena = arena_m or calib_arena
        if arena is None:
            raise ConfigError(f"{rest}: the calibration file names no 'arena_m'; give --arena W_M,H_M")
        return camera, arena
    raise ConfigError(
        f"--camera = {short_repr(text)}: unknown camera kind {short_repr(kind)}; expected {CAMERA_SPEC_HELP}"
    )
