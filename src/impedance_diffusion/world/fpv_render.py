"""First-person-view rendering by vectorised ray casting: what the leader's forward camera sees.

The scene is the floor plane ``z = 0`` (with the top view's floor colour, tile texture and shadows), the arena's
boundary walls and ceiling, and every obstacle as a solid with its real height:

- cylinder: a vertical cylinder; human: a cylinder body and a spherical head (skin colour);
- chair: a seat box to half its height and a back box to its full height; trolley: a box;
- gate: two post cylinders and a top bar box at its height; wall: a box up to the ceiling.

Every pixel's ray is intersected with every solid at once (numpy, (rays, solids) arrays) and the nearest hit
wins, so occlusion is exact. Surfaces are shaded with a fixed light (ambient plus Lambert). The image may be
supersampled and block-averaged; the floor mask and the depth are those of the pixel-centre rays, so they agree
exactly with :meth:`FPVCamera.pixels_to_metres`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from impedance_diffusion.errors import field_error
from impedance_diffusion.validation import (
    check_fields,
    check_finite,
    check_int,
    check_range,
    check_tuple,
    set_checked,
)
from impedance_diffusion.world.augment import AugmentConfig, apply_photometric
from impedance_diffusion.world.fpv_camera import FPVCamera
from impedance_diffusion.world.geometry import union_signed_distance_m
from impedance_diffusion.world.palette import CLASS_COLOURS_RGB, FLOOR_RGB, SKIN_RGB, pick
from impedance_diffusion.world.scenario import DEFAULT_SIZES_M, Obstacle, Scenario

#: Surface ids of a ray hit (solids are numbered from ``SOLID_ID0`` on).
FLOOR_ID, CEILING_ID, BOUNDARY_ID, SOLID_ID0 = 0, 1, 2, 3
_EPS = 1e-9
_CEILING_RGB = np.array([196.0, 196.0, 200.0])


@dataclass(frozen=True)
class FPVRenderConfig:
    """Rendering settings.

    Attributes:
        ceiling_m: height of the ceiling and the arena's boundary walls (walls reach it).
        supersample: the image is rendered at ``supersample`` times the size and block-averaged (1 = off).
        light_dir: direction towards the light (normalised internally), world frame.
        ambient: share of light that reaches every surface, in [0, 1].
    """

    ceiling_m: float = 2.6
    supersample: int = 2
    light_dir: tuple[float, float, float] = (0.35, 0.25, 1.0)
    ambient: float = 0.45

    def __post_init__(self) -> None:
        source = type(self).__name__
        check_fields(self, check_range, ("ceiling_m",), 0.0, None, low_open=True)
        check_fields(self, check_int, ("supersample",), 1, 4)
        check_fields(self, check_range, ("ambient",), 0.0, 1.0)
        light = check_tuple(check_finite, source, "light_dir", self.light_dir, length=3)
        if math.hypot(*light) < 1e-9:
            raise field_error(source, "light_dir", self.light_dir, "must not be the zero vector")
        set_checked(self, "light_dir", light)


@dataclass(frozen=True)
class FPVRender:
    """One FPV view (H, W the camera's image size).

    Attributes:
        image: (H, W, 3) uint8 RGB.
        floor_mask: (H, W) bool, True where the pixel-centre ray's nearest hit is the floor (visible floor).
        depth_m: (H, W) float, distance in metres from the camera centre along the pixel-centre ray to the
            nearest surface (the scene is closed by walls and ceiling, so it is finite).
        surface_id: (H, W) int, what the pixel-centre ray hits (``FLOOR_ID``, ``CEILING_ID``, ``BOUNDARY_ID``
            or ``SOLID_ID0 + k`` for solid ``k``).
    """

    image: np.ndarray
    floor_mask: np.ndarray
    depth_m: np.ndarray
    surface_id: np.ndarray


@dataclass(frozen=True)
class RayHits:
    """Nearest hits of N rays: ``t_m`` (N,) distances, ``normal`` (N, 3), ``surface_id`` (N,) int."""

    t_m: np.ndarray
    normal: np.ndarray
    surface_id: np.ndarray


def _height(obstacle: Obstacle) -> float:
    if obstacle.height_m > 0:
        return float(obstacle.height_m)
    return float(DEFAULT_SIZES_M[obstacle.kind]["height_m"])


class FPVScene:
    """The solids of a scenario at one instant, with their colours, ready for ray casting.

    Args:
        scenario: the scene.
        t_s: time at which moving obstacles are placed.
        rng: colour choice; ``None`` gives the fixed first colour of each class (as the top view).
        config: rendering settings (ceiling height).
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        t_s: float = 0.0,
        rng: np.random.Generator | None = None,
        config: FPVRenderConfig = FPVRenderConfig(),
    ) -> None:
        self.scenario, self.t_s, self.config = scenario, t_s, config
        cylinders: list[tuple] = []  # (cx, cy, r, z0, z1, id)
        boxes: list[tuple] = []  # (cx, cy, hl, hw, yaw, z0, z1, id)
        spheres: list[tuple] = []  # (cx, cy, cz, r, id)
        colours: list[np.ndarray] = []

        def add(store: list, params: tuple, colour: np.ndarray) -> None:
            store.append((*params, SOLID_ID0 + len(colours)))
            colours.append(np.asarray(colour, dtype=float))

        for i, o in enumerate(scenario.obstacles):
            colour = (
                np.asarray(o.color_rgb, dtype=float)
                if o.color_rgb is not None
                else pick(rng, CLASS_COLOURS_RGB[o.kind], i)
            )
            x, y = o.position_at(t_s)
            h, c, s = _height(o), math.cos(o.yaw_rad), math.sin(o.yaw_rad)
            if o.kind == "cylinder":
                add(cylinders, (x, y, o.radius_m, 0.0, h), colour)
            elif o.kind == "human":
                head_r = 0.45 * o.radius_m
                add(cylinders, (x, y, o.radius_m, 0.0, h - 2 * head_r), colour)
                add(spheres, (x, y, h - head_r, head_r), pick(rng, SKIN_RGB, i))
            elif o.kind == "chair":
                hl, hw = o.length_m / 2, o.width_m / 2
                back = 0.18 * hl
                add(boxes, (x, y, hl, hw, o.yaw_rad, 0.0, 0.5 * h), colour)
                bx, by = x - (hl - back) * c, y - (hl - back) * s
                add(boxes, (bx, by, back, hw, o.yaw_rad, 0.0, h), 0.6 * colour)
            elif o.kind in ("trolley", "unknown"):
                add(boxes, (x, y, o.length_m / 2, o.width_m / 2, o.yaw_rad, 0.0, h), colour)
            elif o.kind == "gate":
                posts = o.gate_post_centres_m(t_s)
                for px, py in posts:
                    add(cylinders, (float(px), float(py), o.post_radius_m, 0.0, h), colour)
                mid = posts.mean(axis=0)
                half = float(np.hypot(*(posts[0] - posts[1]))) / 2 + o.post_radius_m
                bar = max(2 * o.post_radius_m, 0.05)
                add(
                    boxes,
                    (float(mid[0]), float(mid[1]), o.post_radius_m, half, o.yaw_rad, h - bar, h),
                    0.7 * colour + 70,
                )
            elif o.kind == "wall":
                top = max(h, config.ceiling_m)
                add(boxes, (x, y, o.length_m / 2, o.width_m / 2, o.yaw_rad, 0.0, top), colour)
            else:  # pragma: no cover - the scenario validates kinds
                raise ValueError(f"unknown obstacle kind {o.kind!r}")
        self._cyl = np.array(cylinders, dtype=float).reshape(-1, 6)
        self._box = np.array(boxes, dtype=float).reshape(-1, 8)
        self._sph = np.array(spheres, dtype=float).reshape(-1, 5)
        self.floor_rgb = pick(rng, FLOOR_RGB)
        self.boundary_rgb = 0.6 * self.floor_rgb + 0.4 * pick(rng, CLASS_COLOURS_RGB["wall"])
        self.solid_rgb = np.array(colours, dtype=float).reshape(-1, 3)

    # --- intersections ----------------------------------------------------------------------------------

    def _room(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Exit of the closed room (floor, ceiling, boundary walls): t (N,), normal (N, 3), id (N,)."""
        a = self.scenario.arena
        lo = np.array([0.0, 0.0, 0.0])
        hi = np.array([a.width_m, a.height_m, self.config.ceiling_m])
        with np.errstate(divide="ignore", invalid="ignore"):
            t_axes = np.where(d > _EPS, (hi - o) / d, np.where(d < -_EPS, (lo - o) / d, np.inf))
        axis = np.argmin(t_axes, axis=1)
        t = t_axes[np.arange(len(d)), axis]
        normal = np.zeros_like(d)
        normal[np.arange(len(d)), axis] = -np.sign(d[np.arange(len(d)), axis])
        ids = np.where(axis == 2, np.where(d[:, 2] < 0, FLOOR_ID, CEILING_ID), BOUNDARY_ID)
        return t, normal, ids

    def _cylinders(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, P) hit distances and (N, P) 'hit the side' flags (else a cap) against vertical cylinders."""
        cx, cy, r, z0, z1 = (self._cyl[:, k] for k in range(5))
        ox, oy = o[0] - cx, o[1] - cy  # (P,)
        dx, dy, dz = d[:, :1], d[:, 1:2], d[:, 2:3]  # (N, 1)
        a = dx * dx + dy * dy
        b = 2 * (ox * dx + oy * dy)
        c = ox * ox + oy * oy - r * r
        disc = b * b - 4 * a * c
        with np.errstate(invalid="ignore", divide="ignore"):
            t_side = (-b - np.sqrt(disc)) / (2 * a)
            z_side = o[2] + t_side * dz
            side_ok = (disc >= 0) & (t_side > _EPS) & (z_side >= z0) & (z_side <= z1)
            t_side = np.where(side_ok, t_side, np.inf)
            t_cap = np.full_like(t_side, np.inf)
            for z_plane in (z1, z0):
                tp = (z_plane - o[2]) / np.where(np.abs(dz) > _EPS, dz, np.nan)
                hx, hy = ox + tp * dx, oy + tp * dy
                ok = (tp > _EPS) & (hx * hx + hy * hy <= r * r) & (z_plane > 0)
                t_cap = np.where(ok & (tp < t_cap), tp, t_cap)
        return np.minimum(t_side, t_cap), t_side <= t_cap

    def _boxes(self, o: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, P) hit distances and (N, P) entering axis (0 = local x, 1 = local y, 2 = z) against boxes."""
        cx, cy, hl, hw, yaw, z0, z1 = (self._box[:, k] for k in range(7))
        c, s = np.cos(yaw), np.sin(yaw)
        px, py = o[0] - cx, o[1] - cy
        lox, loy = c * px + s * py, -s * px + c * py  # (P,)
        ldx = c * d[:, :1] + s * d[:, 1:2]  # (N, P)
        ldy = -s * d[:, :1] + c * d[:, 1:2]
        ldz = np.broadcast_to(d[:, 2:3], ldx.shape)
        near, far = [], []
        for lo_, hi_, oo, dd in ((-hl, hl, lox, ldx), (-hw, hw, loy, ldy), (z0, z1, o[2], ldz)):
            safe = np.where(np.abs(dd) > _EPS, dd, _EPS)
            t1, t2 = (lo_ - oo) / safe, (hi_ - oo) / safe
            parallel_inside = (np.abs(dd) <= _EPS) & (oo >= lo_) & (oo <= hi_)
            parallel_outside = (np.abs(dd) <= _EPS) & ~parallel_inside
            tn = np.where(parallel_inside, -np.inf, np.where(parallel_outside, np.inf, np.minimum(t1, t2)))
            tf = np.where(parallel_inside, np.inf, np.where(parallel_outside, -np.inf, np.maximum(t1, t2)))
            near.append(tn)
            far.append(tf)
        near_all = np.stack(near)  # (3, N, P)
        t_near, t_far = near_all.max(axis=0), np.min(np.stack(far), axis=0)
        hit = (t_near <= t_far) & (t_near > _EPS)
        return np.where(hit, t_near, np.inf), near_all.argmax(axis=0)

    def _spheres(self, o: np.ndarray, d: np.ndarray) -> np.ndarray:
        """(N, P) hit distances against spheres (``d`` unit)."""
        oc = o[None, :] - self._sph[:, :3]  # (P, 3)
        b = d @ oc.T  # (N, P)
        c = np.einsum("pk,pk->p", oc, oc) - self._sph[:, 3] ** 2
        disc = b * b - c
        with np.errstate(invalid="ignore"):
            t = -b - np.sqrt(disc)
        return np.where((disc >= 0) & (t > _EPS), t, np.inf)

    def cast(self, origin_m: np.ndarray, directions: np.ndarray) -> RayHits:
        """Nearest hits of rays from one origin.

        Args:
            origin_m: (3,) ray origin in metres, inside the room and outside every solid.
            directions: (N, 3) unit directions.

        Returns:
            A :class:`RayHits` (every ray hits something: the room is closed).
        """
        o = np.asarray(origin_m, dtype=float).reshape(3)
        d = np.asarray(directions, dtype=float).reshape(-1, 3)
        n = len(d)
        t, normal, ids = self._room(o, d)
        rows = np.arange(n)
        if len(self._cyl):
            tc, side = self._cylinders(o, d)
            k = np.argmin(tc, axis=1)
            tk = tc[rows, k]
            better = tk < t
            if better.any():
                hit = o + tk[better, None] * d[better]
                centre = self._cyl[k[better], :2]
                radial = np.zeros((int(better.sum()), 3))
                radial[:, :2] = (hit[:, :2] - centre) / self._cyl[k[better], 2:3]
                cap = np.zeros_like(radial)
                cap[:, 2] = np.where(hit[:, 2] >= self._cyl[k[better], 4] - 1e-6, 1.0, -1.0)
                normal[better] = np.where(side[rows, k][better][:, None], radial, cap)
                t = np.where(better, tk, t)
                ids = np.where(better, self._cyl[k, 5].astype(int), ids)
        if len(self._box):
            tb, axis = self._boxes(o, d)
            k = np.argmin(tb, axis=1)
            tk = tb[rows, k]
            better = tk < t
            if better.any():
                yaw = self._box[k[better], 4]
                ax = axis[rows, k][better]
                c, s = np.cos(yaw), np.sin(yaw)
                db = d[better]
                ldx, ldy = c * db[:, 0] + s * db[:, 1], -s * db[:, 0] + c * db[:, 1]
                local = np.zeros((int(better.sum()), 3))
                local[ax == 0, 0] = -np.sign(ldx[ax == 0])
                local[ax == 1, 1] = -np.sign(ldy[ax == 1])
                local[ax == 2, 2] = -np.sign(db[ax == 2, 2])
                world = np.stack(
                    [c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1], local[:, 2]], 1
                )
                normal[better] = world
                t = np.where(better, tk, t)
                ids = np.where(better, self._box[k, 7].astype(int), ids)
        if len(self._sph):
            ts = self._spheres(o, d)
            k = np.argmin(ts, axis=1)
            tk = ts[rows, k]
            better = tk < t
            if better.any():
                hit = o + tk[better, None] * d[better]
                normal[better] = (hit - self._sph[k[better], :3]) / self._sph[k[better], 3:4]
                t = np.where(better, tk, t)
                ids = np.where(better, self._sph[k, 4].astype(int), ids)
        return RayHits(t, normal, ids)

    # --- shading ----------------------------------------------------------------------------------------

    def shade(
        self,
        origin_m: np.ndarray,
        directions: np.ndarray,
        hits: RayHits,
        *,
        texture: tuple[float, float, float, float] | None = None,
        shadow: tuple[float, float, float] | None = None,
    ) -> np.ndarray:
        """(N, 3) float colours in 0-255 units of the hits.

        Args:
            origin_m: (3,) ray origin.
            directions: (N, 3) ray directions.
            hits: their :meth:`cast` result.
            texture: floor tile texture ``(tile_m, phase_x_m, phase_y_m, strength)`` or None.
            shadow: floor shadow ``(offset_x_m, offset_y_m, strength)`` or None.
        """
        light = np.asarray(self.config.light_dir, dtype=float)
        light = light / np.linalg.norm(light)
        ambient = self.config.ambient
        lambert = ambient + (1 - ambient) * np.clip(hits.normal @ light, 0.0, 1.0)
        ids = hits.surface_id
        base = np.empty((len(ids), 3))
        base[ids == FLOOR_ID] = self.floor_rgb
        base[ids == CEILING_ID] = _CEILING_RGB
        base[ids == BOUNDARY_ID] = self.boundary_rgb
        solid = ids >= SOLID_ID0
        base[solid] = self.solid_rgb[ids[solid] - SOLID_ID0]
        out = base * lambert[:, None]
        out[ids == CEILING_ID] = _CEILING_RGB  # the ceiling is lit by the room's lamps, not shaded
        floor = ids == FLOOR_ID
        if floor.any() and (texture is not None or shadow is not None):
            xy = np.asarray(origin_m)[:2] + hits.t_m[floor, None] * np.asarray(directions)[floor, :2]
            if texture is not None:
                tile, phx, phy, strength = texture
                fx = np.abs(((xy[:, 0] + phx) / tile) % 1.0 - 0.5)
                fy = np.abs(((xy[:, 1] + phy) / tile) % 1.0 - 0.5)
                out[floor] += (-strength * (np.maximum(fx, fy) > 0.47))[:, None]
            if shadow is not None:
                offset, strength = np.array(shadow[:2]), shadow[2]
                sd = union_signed_distance_m(self.scenario.footprint(self.t_s), xy - offset)
                alpha = np.clip(0.5 - sd / 0.04, 0.0, 1.0) * strength
                out[floor] *= (1 - alpha)[:, None]
        return out


def _augment_draws(
    augment: AugmentConfig | None, rng: np.random.Generator | None
) -> tuple[tuple | None, tuple | None]:
    """Floor texture and shadow parameters, drawn like the top view's (same probabilities and ranges)."""
    if augment is None or rng is None:
        return None, None
    texture = shadow = None
    if augment.floor_texture_prob > rng.random():
        tile = rng.uniform(0.3, 0.8)
        phase = rng.uniform(0, tile, size=2)
        texture = (float(tile), float(phase[0]), float(phase[1]), float(rng.uniform(6, 18)))
    if augment.shadow_prob > rng.random():
        offset = rng.uniform(-1, 1, size=2) * augment.shadow_offset_m
        shadow = (float(offset[0]), float(offset[1]), float(augment.shadow_strength))
    return texture, shadow


def render_fpv(
    scenario: Scenario,
    camera: FPVCamera,
    *,
    t_s: float = 0.0,
    rng: np.random.Generator | None = None,
    augment: AugmentConfig | None = None,
    config: FPVRenderConfig = FPVRenderConfig(),
    scene: FPVScene | None = None,
) -> FPVRender:
    """Ray-cast the scenario into the FPV camera.

    Args:
        scenario: the scene.
        camera: the FPV camera (its size is the image size).
        t_s: time at which moving obstacles are placed.
        rng: colour choice and augmentation randomness; ``None`` gives fixed colours and no augmentation.
        augment: photometric augmentation (floor texture, shadows, lighting, blur, noise) as in the top view;
            ``None`` for none.
        config: rendering settings.
        scene: a prebuilt :class:`FPVScene` of the same scenario (skips building it again).

    Returns:
        An :class:`FPVRender`.
    """
    scene = scene if scene is not None else FPVScene(scenario, t_s=t_s, rng=rng, config=config)
    h, w = camera.height_px, camera.width_px
    origin = np.asarray(camera.position_m, dtype=float)
    texture, shadow = _augment_draws(augment, rng)
    centre_rays = camera.image_rays()
    centre = scene.cast(origin, centre_rays)
    s = config.supersample
    if s == 1:
        image = scene.shade(origin, centre_rays, centre, texture=texture, shadow=shadow).reshape(h, w, 3)
    else:
        fine_cam = FPVCamera(
            camera.position_m, camera.yaw_rad, camera.pitch_down_deg, camera.hfov_deg, w * s, h * s
        )
        rays = fine_cam.image_rays()
        fine = scene.shade(origin, rays, scene.cast(origin, rays), texture=texture, shadow=shadow)
        image = fine.reshape(h, s, w, s, 3).mean(axis=(1, 3))
    if augment is not None and rng is not None:
        image = apply_photometric(image, augment, rng)
    return FPVRender(
        image=np.clip(np.rint(image), 0, 255).astype(np.uint8),
        floor_mask=(centre.surface_id == FLOOR_ID).reshape(h, w),
        depth_m=centre.t_m.reshape(h, w),
        surface_id=centre.surface_id.reshape(h, w),
    )
