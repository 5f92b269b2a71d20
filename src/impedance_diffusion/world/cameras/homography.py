"""A plane-to-image homography, fitted with scikit-image to four or more marked floor points."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from impedance_diffusion.errors import ConfigError, InputError, short_repr
from impedance_diffusion.world.cameras.base import as_points, check_image_size

#: A fit whose normalised matrix has a larger condition number is refused as degenerate.
MAX_CONDITION = 1e8
#: Smallest triangle area (relative to the points' spread squared) of three of four marks.
MIN_RELATIVE_AREA = 1e-6
#: A fit whose RMS reprojection error exceeds this fraction of the image diagonal is refused.
MAX_RMS_FRACTION = 0.02


def _normaliser(points: np.ndarray) -> np.ndarray:
    """3x3 similarity moving ``points`` (N, 2) to zero mean and mean distance sqrt(2) (Hartley)."""
    centre = points.mean(axis=0)
    spread = float(np.mean(np.linalg.norm(points - centre, axis=1)))
    scale = np.sqrt(2.0) / spread if spread > 0 else 1.0
    return np.array([[scale, 0, -scale * centre[0]], [0, scale, -scale * centre[1]], [0, 0, 1.0]])


def _check_spread(points: np.ndarray, what: str) -> None:
    """Refuse points that are (nearly) collinear: all of them, or three of a set of four."""
    centred = points - points.mean(axis=0)
    singular = np.linalg.svd(centred, compute_uv=False)
    spread2 = float(np.mean(np.sum(centred**2, axis=1)))
    degenerate = spread2 <= 0 or singular[1] < 1e-6 * singular[0]
    if not degenerate and len(points) == 4:
        for a, b, c in itertools.combinations(points, 3):
            area = abs((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])) / 2
            degenerate |= area < MIN_RELATIVE_AREA * spread2
    if degenerate:
        raise InputError(f"homography: the {what} points are degenerate (three or more collinear)")


def _w(h: np.ndarray, points: np.ndarray) -> np.ndarray:
    """(N,) homogeneous scale of ``h`` applied to ``points`` (N, 2)."""
    return points @ h[2, :2] + h[2, 2]


@dataclass(frozen=True)
class HomographyCamera:
    """A plane-to-image homography, e.g. fitted to four marked floor points of a user's own photo.

    Attributes:
        matrix: 3x3, maps homogeneous metres ``(x, y, 1)`` to homogeneous pixels.
        width_px, height_px: image size.
    """

    matrix: tuple[tuple[float, float, float], ...]
    width_px: int
    height_px: int

    def __post_init__(self) -> None:
        try:
            h = np.asarray(self.matrix, dtype=float)
        except (TypeError, ValueError):
            h = np.zeros(0)
        if h.shape != (3, 3) or not np.isfinite(h).all():
            raise ConfigError(
                f"HomographyCamera: field 'matrix' = {short_repr(self.matrix)}: must be a finite 3x3"
            )
        if abs(np.linalg.det(h)) < 1e-300 or np.linalg.cond(h) > 1e15:
            raise ConfigError("HomographyCamera: field 'matrix': is singular")
        object.__setattr__(self, "matrix", tuple(tuple(float(c) for c in row) for row in h))
        check_image_size("HomographyCamera", self.width_px, self.height_px)

    @classmethod
    def from_correspondences(
        cls, points_px: np.ndarray, points_m: np.ndarray, width_px: int, height_px: int
    ) -> HomographyCamera:
        """Fit the homography from >= 4 pixel/metre pairs (scikit-image ``ProjectiveTransform``, least squares).

        Args:
            points_px: (N, 2) marked pixels ``(u, v)``.
            points_m: (N, 2) the same marks on the floor, metres.
            width_px, height_px: image size.

        Raises:
            InputError: fewer than 4 pairs, non-finite values, degenerate (collinear) marks, an ill-conditioned
                fit, pairs that do not fit one homography, or a homography that folds (the floor's horizon
                crosses the image or the marks).
        """
        from skimage.transform import ProjectiveTransform

        px, pm = as_points(points_px), as_points(points_m)
        if px.shape[0] < 4 or px.shape != pm.shape:
            raise InputError(
                f"homography: need at least 4 matching pixel/metre points, got {px.shape[0]} and {pm.shape[0]}"
            )
        if not (np.isfinite(px).all() and np.isfinite(pm).all()):
            raise InputError("homography: points must be finite")
        _check_spread(px, "pixel")
        _check_spread(pm, "floor")
        fit = ProjectiveTransform.from_estimate(pm, px)
        if not fit:
            raise InputError(
                "homography: the points are degenerate or folded (no projective fit; check their order)"
            )
        h = np.asarray(fit.params, dtype=float)
        normalised = _normaliser(px) @ h @ np.linalg.inv(_normaliser(pm))
        if not np.isfinite(h).all() or np.linalg.cond(normalised) > MAX_CONDITION:
            raise InputError("homography: the points are degenerate (ill-conditioned fit)")
        h = h / h[2, 2] if abs(h[2, 2]) > 1e-12 else h / np.linalg.norm(h)
        camera = cls(tuple(tuple(float(c) for c in row) for row in h), int(width_px), int(height_px))
        camera.check_no_fold(pm)
        rms = float(np.sqrt(np.mean(np.sum((camera.metres_to_pixels(pm) - px) ** 2, axis=1))))
        limit = MAX_RMS_FRACTION * float(np.hypot(width_px, height_px))
        if not rms <= limit:
            raise InputError(
                f"homography: the {len(px)} pairs do not fit one plane (RMS reprojection error {rms:.1f} px > "
                f"{limit:.1f} px)"
            )
        return camera

    def check_no_fold(self, points_m: np.ndarray | None = None) -> None:
        """Refuse a homography that folds: its horizon line crosses the image (or the floor marks given).

        Raises:
            InputError: naming where the fold lies.
        """
        h = self._matrix()
        w, hh = self.width_px, self.height_px
        corners_px = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, hh - 0.5], [-0.5, hh - 0.5]])
        scale = _w(np.linalg.inv(h), corners_px)
        if not (np.all(scale > 0) or np.all(scale < 0)):
            raise InputError("homography folds: the floor's horizon line crosses the image")
        if points_m is not None:
            scale = _w(h, as_points(points_m))
            if not (np.all(scale > 0) or np.all(scale < 0)):
                raise InputError(
                    "homography folds: the floor marks lie on both sides of its horizon (check their order)"
                )

    def _matrix(self) -> np.ndarray:
        return np.asarray(self.matrix, dtype=float)

    @staticmethod
    def _apply(h: np.ndarray, points: np.ndarray) -> np.ndarray:
        homog = np.hstack([points, np.ones((points.shape[0], 1))]) @ h.T
        with np.errstate(divide="ignore", invalid="ignore"):
            return homog[:, :2] / homog[:, 2:3]

    def metres_to_pixels(self, points_m: np.ndarray) -> np.ndarray:
        return self._apply(self._matrix(), as_points(points_m))

    def pixels_to_metres(self, points_px: np.ndarray) -> np.ndarray:
        return self._apply(np.linalg.inv(self._matrix()), as_points(points_px))
