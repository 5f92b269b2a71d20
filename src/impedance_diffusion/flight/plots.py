"""Figures of one flight: paper-style top view, distance and speed over time, and a GIF.

Matplotlib runs with the Agg backend (no display); every function writes one file and returns its path.
Obstacles are drawn in the colours of the rendered scene (:mod:`~impedance_diffusion.world.render`: the
obstacle's own ``color_rgb``, else its class's first palette colour) and every class present is named in a
legend. Moving obstacles appear in the top view at several times, fading from their start (faint) to their
last position (solid), with their track dotted. The GIF plays at ``fps`` frames per second (each frame lasts
:func:`gif_frame_ms`: GIF stores frame times in hundredths of a second), is :data:`GIF_SIZE_PX` pixels square
and shares one palette over all frames.
"""

from __future__ import annotations

import io
from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Circle, Patch, Polygon  # noqa: E402
from PIL import Image  # noqa: E402

from impedance_diffusion.atomic_io import write_bytes_atomic  # noqa: E402
from impedance_diffusion.flight.metrics import FlightLog, distances_over_time  # noqa: E402
from impedance_diffusion.world.geometry import Disc  # noqa: E402
from impedance_diffusion.world.obstacle_field import ObstacleField  # noqa: E402
from impedance_diffusion.world.palette import CLASS_COLOURS_RGB  # noqa: E402
from impedance_diffusion.world.scenario import Obstacle, Scenario  # noqa: E402

#: Smallest side of the GIF in pixels.
GIF_SIZE_PX = 512
#: Moving obstacles are drawn at this many times in the top view.
GHOST_COUNT = 5
LEADER_COLOUR = "#e6007e"
FOLLOWER_COLOUR = "#f08a24"


def obstacle_colour(obstacle: Obstacle) -> tuple[float, float, float]:
    """The obstacle's colour in the rendered scene as matplotlib RGB in [0, 1]: its own ``color_rgb`` or the
    first palette colour of its class (what the renderer draws without a random generator)."""
    rgb = obstacle.color_rgb or CLASS_COLOURS_RGB.get(obstacle.kind, ((120, 120, 120),))[0]
    return tuple(c / 255.0 for c in rgb)


def _class_colour(scenario: Scenario, kind: str) -> tuple[float, float, float]:
    for obstacle in scenario.obstacles:
        if obstacle.kind == kind:
            return obstacle_colour(obstacle)
    return (0.5, 0.5, 0.5)


def _class_handles(scenario: Scenario) -> list:
    """One legend patch per obstacle class present (walking ones marked)."""
    handles = []
    for kind in sorted({o.kind for o in scenario.obstacles}):
        moving = any(o.motion is not None for o in scenario.obstacles if o.kind == kind)
        label = f"{kind} (walking: faint = earlier)" if moving else kind
        handles.append(Patch(color=_class_colour(scenario, kind), alpha=0.7, label=label))
    return handles


def _draw_obstacles(ax, scenario: Scenario, centres_m: np.ndarray, alpha: float = 0.7) -> list:
    """Draw every obstacle footprint with its centre at ``centres_m`` (O, 2); return the artists."""
    artists = []
    for obstacle, (cx, cy) in zip(scenario.obstacles, centres_m, strict=True):
        dx, dy = cx - obstacle.x_m, cy - obstacle.y_m
        colour = obstacle_colour(obstacle)
        for prim in obstacle.footprint(0.0):
            prim = prim.translated(dx, dy)
            if isinstance(prim, Disc):
                patch = Circle((prim.cx_m, prim.cy_m), prim.radius_m, color=colour, alpha=alpha)
            else:
                c, s = np.cos(prim.yaw_rad), np.sin(prim.yaw_rad)
                local = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [
                    prim.half_length_m,
                    prim.half_width_m,
                ]
                corners = local @ np.array([[c, s], [-s, c]]) + [prim.cx_m, prim.cy_m]
                patch = Polygon(corners, closed=True, color=colour, alpha=alpha)
            ax.add_patch(patch)
            artists.append(patch)
    return artists


def _scene_axes(ax, scenario: Scenario) -> None:
    ax.set_xlim(0, scenario.arena.width_m)
    ax.set_ylim(0, scenario.arena.height_m)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def plot_top_view(log: FlightLog, scenario: Scenario, path_m: np.ndarray, out_path: str | Path) -> Path:
    """Top view: obstacle footprints, the global path and every drone's path coloured by speed.

    Static obstacles are drawn once; moving ones at :data:`GHOST_COUNT` times of the flight, fading from
    faint (early) to solid (the end), with their track dotted. The leader's path is thick, the followers'
    thinner; the drones' positions at the end of the flight are marked (leader: large circle, followers:
    small circles) and every class is named in the legend.
    """
    out_path = Path(out_path)
    fig, ax = plt.subplots(figsize=(7.0, 5.6), dpi=110)
    _scene_axes(ax, scenario)
    if log.num_steps:
        moving = np.array(
            [np.ptp(log.obstacle_xy_m[:, j], axis=0).max() > 1e-6 for j in range(log.obstacle_xy_m.shape[1])],
            bool,
        )
        static = Scenario(
            "",
            scenario.arena,
            tuple(o for o, m in zip(scenario.obstacles, moving, strict=True) if not m),
            scenario.start_m,
            scenario.goal_m,
        )
        _draw_obstacles(ax, static, log.obstacle_xy_m[-1][~moving])
        ghosts = np.unique(np.linspace(0, log.num_steps - 1, GHOST_COUNT).round().astype(int))
        for j in np.flatnonzero(moving):
            one = Scenario("", scenario.arena, (scenario.obstacles[j],), scenario.start_m, scenario.goal_m)
            for rank, k in enumerate(ghosts):
                fade = 0.12 + 0.58 * (rank + 1) / len(ghosts)
                _draw_obstacles(ax, one, log.obstacle_xy_m[k, j : j + 1], alpha=fade)
                ax.annotate(
                    f"{log.t_s[k]:.0f} s",
                    log.obstacle_xy_m[k, j],
                    fontsize=6,
                    ha="center",
                    va="center",
                    color="white" if rank == len(ghosts) - 1 else "black",
                )
            track = log.obstacle_xy_m[:, j]
            ax.plot(track[:, 0], track[:, 1], ":", color=obstacle_colour(scenario.obstacles[j]), lw=1)
    ax.plot(path_m[:, 0], path_m[:, 1], "--", color="black", lw=1)
    speed = log.speeds_m_s()
    vmax = max(float(speed.max()) if speed.size else 1.0, 1e-3)
    line = None
    for i in range(log.pos_m.shape[1]):
        xy = log.pos_m[:, i, :2]
        if len(xy) < 2:
            continue
        segs = np.stack([xy[:-1], xy[1:]], axis=1)
        line = LineCollection(
            segs, cmap="viridis", norm=plt.Normalize(0, vmax), linewidths=3.0 if i == 0 else 1.4
        )
        line.set_array(0.5 * (speed[:-1, i] + speed[1:, i]))
        ax.add_collection(line)
    if log.num_steps:
        end = log.pos_m[-1, :, :2]
        ax.plot(end[1:, 0], end[1:, 1], "o", mfc="white", mec="black", ms=4, ls="none")
        ax.plot(end[0, 0], end[0, 1], "o", mfc=LEADER_COLOUR, mec="black", ms=8, ls="none")
    ax.plot(*scenario.start_m, "o", color="green", ms=8)
    ax.plot(*scenario.goal_m, "*", color="red", ms=12)
    if line is not None:
        fig.colorbar(line, ax=ax, label="speed (m/s)")
    handles = [
        Line2D([], [], ls="--", color="black", lw=1, label="global path"),
        Line2D([], [], marker="o", color="green", ls="none", ms=8, label="start"),
        Line2D([], [], marker="*", color="red", ls="none", ms=12, label="goal"),
        Line2D(
            [], [], marker="o", mfc=LEADER_COLOUR, mec="black", ls="none", ms=8, label="leader at the end"
        ),
        Line2D([], [], marker="o", mfc="white", mec="black", ls="none", ms=4, label="followers at the end"),
        *_class_handles(scenario),
    ]
    ax.legend(handles=handles, loc="upper left", fontsize=6, framealpha=0.8)
    ax.set_title(f"{scenario.name}: leader (thick) and followers, coloured by speed")
    fig.tight_layout()
    _save_png(fig, out_path)
    plt.close(fig)
    return out_path


def _shade(ax, t_s: np.ndarray, mask: np.ndarray, colour: str, label: str) -> None:
    if not mask.any():
        return
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    for k, (a, b) in enumerate(zip(edges[::2], edges[1::2], strict=True)):
        ax.axvspan(
            t_s[a], t_s[min(b, len(t_s) - 1)], color=colour, alpha=0.15, label=label if k == 0 else None
        )


def plot_time_series(log: FlightLog, scenario: Scenario, out_path: str | Path) -> Path:
    """Two panels over time: each drone's distance to the nearest obstacle surface, and its speed.

    Spans where a follower's formation link is in the soft (human) set are shaded.
    """
    out_path = Path(out_path)
    fig, (ax_d, ax_v) = plt.subplots(2, 1, figsize=(7.0, 5.0), dpi=110, sharex=True)
    t = log.t_s
    field = ObstacleField(scenario.obstacles)
    human = log.human_mode.any(axis=1) if log.human_mode.size else np.zeros(len(t), bool)
    if field.num_obstacles and log.num_steps:
        clearance = distances_over_time(log, field).min(axis=2)
        for i in range(clearance.shape[1]):
            ax_d.plot(
                t, clearance[:, i], lw=1.4 if i == 0 else 1.0, label="leader" if i == 0 else f"follower {i}"
            )
    ax_d.axhline(0.0, color="black", lw=0.8)
    ax_d.set_ylabel("distance to nearest\nobstacle surface (m)")
    speed = log.speeds_m_s()
    for i in range(speed.shape[1]):
        ax_v.plot(t, speed[:, i], lw=1.4 if i == 0 else 1.0, label="leader" if i == 0 else f"follower {i}")
    for ax in (ax_d, ax_v):
        _shade(ax, t, human, "#c44e52", "human mode")
        ax.grid(alpha=0.3)
    ax_v.set_ylabel("speed (m/s)")
    ax_v.set_xlabel("time (s)")
    if ax_d.get_legend_handles_labels()[0]:
        ax_d.legend(fontsize=7, loc="upper right")
    ax_d.set_title(f"{scenario.name}: clearance and speed (shaded: soft-obstacle impedance)")
    fig.tight_layout()
    _save_png(fig, out_path)
    plt.close(fig)
    return out_path


def gif_frame_ms(fps: int) -> int:
    """Frame time in milliseconds for ``fps``, on the GIF's grid of 10 ms (what a GIF can store)."""
    return int(round(100.0 / fps)) * 10


def write_animation(
    log: FlightLog,
    scenario: Scenario,
    path_m: np.ndarray,
    out_path: str | Path,
    max_frames: int = 60,
    fps: int = 12,
) -> Path:
    """A GIF of the flight: obstacles move, drones leave trails; at most ``max_frames`` frames.

    Each frame lasts :func:`gif_frame_ms` of ``fps``; the picture is :data:`GIF_SIZE_PX` pixels square with a
    legend (leader, followers, goal, path, obstacle classes). The scene is drawn once; each frame only moves
    the artists.
    """
    out_path = Path(out_path)
    steps = max(log.num_steps, 1)
    frames_idx = np.unique(np.linspace(0, steps - 1, min(max_frames, steps)).round().astype(int))
    dpi = 80
    fig, ax = plt.subplots(figsize=(GIF_SIZE_PX / dpi, GIF_SIZE_PX / dpi), dpi=dpi)
    _scene_axes(ax, scenario)
    ax.plot(path_m[:, 0], path_m[:, 1], "--", color="black", lw=0.8)
    ax.plot(*scenario.goal_m, "*", color="red", ms=10)
    patches, offsets = [], []
    for obstacle in scenario.obstacles:
        drawn = _draw_obstacles(
            ax,
            Scenario("", scenario.arena, (obstacle,), scenario.start_m, scenario.goal_m),
            np.array([[obstacle.x_m, obstacle.y_m]]),
        )
        patches.append(drawn)
        offsets.append([_patch_xy(p) for p in drawn])
    n = log.pos_m.shape[1]
    colours = [LEADER_COLOUR if i == 0 else FOLLOWER_COLOUR for i in range(n)]
    trails = [ax.plot([], [], "-", lw=1.6 if i == 0 else 0.9, color=colours[i])[0] for i in range(n)]
    dots = [
        ax.plot([], [], "o", ms=7 if i == 0 else 4, color=colours[i], mec="black", mew=0.5)[0]
        for i in range(n)
    ]
    handles = [
        Line2D([], [], marker="o", color=LEADER_COLOUR, mec="black", ms=7, label="leader"),
        Line2D([], [], marker="o", color=FOLLOWER_COLOUR, mec="black", ms=4, label="followers"),
        Line2D([], [], marker="*", color="red", ls="none", ms=10, label="goal"),
        Line2D([], [], ls="--", color="black", lw=0.8, label="global path"),
        *_class_handles(scenario),
    ]
    ax.legend(handles=handles, loc="upper left", fontsize=7, framealpha=0.8)
    title = ax.set_title(" ", fontsize=10)
    moving = [
        j
        for j in range(len(scenario.obstacles))
        if log.num_steps and np.ptp(log.obstacle_xy_m[:, j], axis=0).max() > 1e-6
    ]
    animated = [p for j in moving for p in patches[j]] + trails + dots + [title]
    for artist in animated:
        artist.set_animated(True)
    fig.tight_layout()
    fig.canvas.draw()  # the static scene once; each frame redraws only the animated artists over it
    background = fig.canvas.copy_from_bbox(fig.bbox)
    images = []
    for k in frames_idx:
        if log.num_steps:
            for j in moving:
                obstacle = scenario.obstacles[j]
                dx = log.obstacle_xy_m[k, j] - (obstacle.x_m, obstacle.y_m)
                for patch, base in zip(patches[j], offsets[j], strict=True):
                    _move_patch(patch, base, dx)
            for i in range(n):
                trails[i].set_data(log.pos_m[: k + 1, i, 0], log.pos_m[: k + 1, i, 1])
                dots[i].set_data([log.pos_m[k, i, 0]], [log.pos_m[k, i, 1]])
            title.set_text(f"{scenario.name}   t = {log.t_s[k]:.1f} s")
        fig.canvas.restore_region(background)
        for artist in animated:
            fig.draw_artist(artist)
        images.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    palette = Image.fromarray(images[-1]).quantize(colors=96, method=Image.Quantize.MEDIANCUT)  # all trails
    frames = [Image.fromarray(im).quantize(palette=palette, dither=Image.Dither.NONE) for im in images]
    buffer = io.BytesIO()
    frames[0].save(
        buffer, format="GIF", save_all=True, append_images=frames[1:], duration=gif_frame_ms(fps), loop=0
    )
    write_bytes_atomic(out_path, buffer.getvalue())
    return out_path


def _save_png(fig, out_path: Path) -> None:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png")
    write_bytes_atomic(out_path, buffer.getvalue())


def _patch_xy(patch) -> np.ndarray:
    return np.array(patch.center) if isinstance(patch, Circle) else patch.get_xy().copy()


def _move_patch(patch, base: np.ndarray, dx: np.ndarray) -> None:
    if isinstance(patch, Circle):
        patch.set_center(tuple(base + dx))
    else:
        patch.set_xy(base + dx)
