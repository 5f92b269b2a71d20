"""Vectorised obstacle geometry for the control loop, the simulator and the flight metrics.

An :class:`ObstacleField` is built once from a scenario's obstacles. It stores every footprint primitive
(discs and oriented boxes) relative to its obstacle's centre, so a query at any time only needs the obstacle
centres ``(O, 2)``: obstacles translate (walking humans) but never rotate.

Distances are measured from a point to the nearest point of each obstacle's footprint (its surface), with the
unit normal pointing away from the obstacle. The paper measures to an obstacle *position* (a motion-capture
point); that is the special case of a disc of radius 0. A gate's footprint is its two posts, so the swarm is
pushed away from the posts, never from the empty middle of the opening.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from impedance_diffusion.world.geometry import Disc, OrientedBox
from impedance_diffusion.world.scenario import Obstacle, schedule_position


@dataclass(frozen=True)
class _Track:
    """Keyframe schedule of one moving obstacle, precomputed (the law of ``Motion.position_at``)."""

    index: int
    times_s: np.ndarray  # (K,)
    points_m: np.ndarray  # (K, 2)
    period_s: float | None


class ObstacleField:
    """Footprints of a fixed set of obstacles, queried for many points at once.

    Args:
        obstacles: the scenario's obstacles, in order; results are indexed like this tuple.
    """

    def __init__(self, obstacles: tuple[Obstacle, ...]) -> None:
        self.obstacles = tuple(obstacles)
        self.kinds: tuple[str, ...] = tuple(o.kind for o in self.obstacles)
        self.soft = np.array([o.is_soft for o in self.obstacles], dtype=bool)
        self.base_xy_m = np.array([o.position_at(0.0) for o in self.obstacles], dtype=float).reshape(-1, 2)
        owner, kind_is_box, offset, params = [], [], [], []
        for i, obstacle in enumerate(self.obstacles):
            cx, cy = self.base_xy_m[i]
            for prim in obstacle.footprint(0.0):
                owner.append(i)
                offset.append((prim.cx_m - cx, prim.cy_m - cy))
                if isinstance(prim, Disc):
                    kind_is_box.append(False)
                    params.append((prim.radius_m, 0.0, 1.0, 0.0))
                elif isinstance(prim, OrientedBox):
                    kind_is_box.append(True)
                    params.append(
                        (
                            prim.half_length_m,
                            prim.half_width_m,
                            math.cos(prim.yaw_rad),
                            math.sin(prim.yaw_rad),
                        )
                    )
                else:  # pragma: no cover - geometry only has the two primitives
                    raise TypeError(f"unsupported primitive {prim!r}")
        order = np.argsort(np.array(kind_is_box, dtype=bool), kind="stable")  # discs first, then boxes
        self._owner = np.array(owner, dtype=int).reshape(-1)[order]
        self._offset = np.array(offset, dtype=float).reshape(-1, 2)[order]
        p = np.array(params, dtype=float).reshape(-1, 4)[order]
        is_box = np.array(kind_is_box, dtype=bool).reshape(-1)[order]
        self._num_discs = int(np.count_nonzero(~is_box))
        self._radius = p[~is_box, 0]
        self._half = p[is_box, :2]
        self._cos = p[is_box, 2]
        self._sin = p[is_box, 3]
        # (O, K) primitive indices per obstacle, padded by repeating the first one (a no-op for the minimum).
        members = [np.flatnonzero(self._owner == i) for i in range(len(self.obstacles))]
        width = max((m.size for m in members), default=1)
        self._table = np.array([np.resize(m, width) for m in members], dtype=int).reshape(-1, width)
        self._tracks = tuple(
            self._make_track(i, o) for i, o in enumerate(self.obstacles) if o.motion is not None
        )

    @staticmethod
    def _make_track(index: int, obstacle: Obstacle) -> _Track:
        times, points, period = obstacle.motion.schedule((obstacle.x_m, obstacle.y_m))
        return _Track(index, times, points, period)

    @property
    def num_obstacles(self) -> int:
        return len(self.obstacles)

    @property
    def is_dynamic(self) -> bool:
        return bool(self._tracks)

    def centres_at(self, t_s: float) -> np.ndarray:
        """(O, 2) obstacle centres in metres at time ``t_s`` (the law of ``Obstacle.position_at``)."""
        out = self.base_xy_m.copy()
        for tr in self._tracks:
            out[tr.index] = schedule_position(tr.times_s, tr.points_m, tr.period_s, t_s)
        return out

    def query(
        self, points_m: np.ndarray, centres_m: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Surface distance and outward normal from every point to every obstacle.

        Args:
            points_m: (N, 2) query points (extra trailing columns such as z are ignored).
            centres_m: (O, 2) obstacle centres; the time-0 centres when None.

        Returns:
            ``(dist_m, normal)``: (N, O) signed distances (negative inside) and (N, O, 2) unit vectors
            pointing from the obstacle's nearest surface point towards the query point (away from the
            obstacle). With no obstacles the shapes are (N, 0) and (N, 0, 2).
        """
        pts = np.asarray(points_m, dtype=float)[..., :2].reshape(1, -1, 2)
        centres = self.base_xy_m if centres_m is None else np.asarray(centres_m, dtype=float)
        dist, normal = self.query_batched(pts, centres.reshape(1, -1, 2))
        return dist[0], normal[0]

    def query_batched(self, points_m: np.ndarray, centres_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`query` for B instants at once: (B, N, 2) points against (B, O, 2) centres.

        Returns:
            (B, N, O) distances and (B, N, O, 2) outward normals.
        """
        pts = np.asarray(points_m, dtype=float)[..., :2]
        b, n, o = pts.shape[0], pts.shape[1], self.num_obstacles
        if o == 0:
            return np.zeros((b, n, 0)), np.zeros((b, n, 0, 2))
        centres = np.asarray(centres_m, dtype=float).reshape(b, o, 2)
        prim_xy = centres[:, self._owner] + self._offset  # (B, P, 2)
        nd = self._num_discs
        dists, normals = [], []
        if nd:
            diff = pts[:, :, None, :] - prim_xy[:, None, :nd, :]
            r = np.hypot(diff[..., 0], diff[..., 1])
            unit = diff / np.maximum(r, 1e-12)[..., None]
            unit[..., 0] += r <= 1e-12  # a point at a disc's centre is pushed along +x
            dists.append(r - self._radius)
            normals.append(unit)
        if nd < prim_xy.shape[1]:
            d, nrm = self._box_query(pts, prim_xy[:, nd:])
            dists.append(d)
            normals.append(nrm)
        dist = dists[0] if len(dists) == 1 else np.concatenate(dists, axis=2)
        normal = normals[0] if len(normals) == 1 else np.concatenate(normals, axis=2)
        col = self._table[:, 0]
        out_d, out_n = dist[:, :, col], normal[:, :, col]
        for k in range(1, self._table.shape[1]):
            col = self._table[:, k]
            dk = dist[:, :, col]
            better = dk < out_d
            out_d = np.where(better, dk, out_d)
            out_n = np.where(better[..., None], normal[:, :, col], out_n)
        return out_d, out_n

    def _box_query(self, pts: np.ndarray, centres: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(B, N, 2) points against (B, Pb, 2) box centres -> (B, N, Pb) distances, (B, N, Pb, 2) normals."""
        c, s = self._cos, self._sin
        dx = pts[:, :, None, 0] - centres[:, None, :, 0]
        dy = pts[:, :, None, 1] - centres[:, None, :, 1]
        qx, qy = c * dx + s * dy, c * dy - s * dx
        ax = np.abs(qx) - self._half[:, 0]
        ay = np.abs(qy) - self._half[:, 1]
        ox, oy = np.maximum(ax, 0.0), np.maximum(ay, 0.0)
        out_d = np.hypot(ox, oy)
        outside = out_d > 0.0
        x_face = ax >= ay
        inv = 1.0 / np.where(outside, out_d, 1.0)
        lx = np.copysign(np.where(outside, ox, x_face) * inv, qx)
        ly = np.copysign(np.where(outside, oy, ~x_face) * inv, qy)
        normal = np.empty(lx.shape + (2,))
        normal[..., 0] = c * lx - s * ly
        normal[..., 1] = s * lx + c * ly
        return np.where(outside, out_d, np.maximum(ax, ay)), normal

    def clearance_m(self, points_m: np.ndarray, centres_m: np.ndarray | None = None) -> np.ndarray:
        """(N,) distance from each point to the nearest obstacle surface (+inf without obstacles)."""
        dist, _ = self.query(points_m, centres_m)
        return dist.min(axis=1) if dist.shape[1] else np.full(dist.shape[0], np.inf)
