"""Figures of one flight: paper-style top view, distance and speed over time, and a small GIF.

Matplotlib runs with the Agg backend (no display); every function writes one file and returns its path.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from impedance_diffusion.flight.metrics import FlightLog, distances_over_time  # noqa: E402
from impedance_diffusion.world.geometry import Disc  # noqa: E402
from impedance_diffusion.world.obstacle_field import ObstacleField  # noqa: E402
from impedance_diffusion.world.scenario import Scenario  # noqa: E402

CLASS_COLOURS = {
    "cylinder": "#4c72b0",
    "chair": "#8172b2",
    "trolley": "#937860",
    "gate": "#55a868",
    "human": "#c44e52",
    "wall": "#555555",
}
DRONE_MARKERS = ("o", "s", "^", "D", "v", "P", "X", "*")


def _draw_obstacles(ax, scenario: Scenario, centres_m: np.ndarray, alpha: float = 0.6) -> list:
    """Draw every obstacle footprint with its centre at ``centres_m`` (O, 2); return the artists."""
    artists = []
    for obstacle, (cx, cy) in zip(scenario.obstacles, centres_m, strict=True):
        dx, dy = cx - obstacle.x_m, cy - obstacle.y_m
        colour = CLASS_COLOURS.get(obstacle.kind, "#777777")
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

    Obstacles are drawn at their final positions with walking obstacles' tracks dotted; the leader's path is
    thick, the followers' thinner.
    """
    out_path = Path(out_path)
    fig, ax = plt.subplots(figsize=(6.0, 5.2), dpi=110)
    _scene_axes(ax, scenario)
    if log.num_steps:
        _draw_obstacles(ax, scenario, log.obstacle_xy_m[-1])
        for j in range(log.obstacle_xy_m.shape[1]):
            track = log.obstacle_xy_m[:, j]
            if np.ptp(track, axis=0).max() > 1e-6:
                ax.plot(
                    track[:, 0],
                    track[:, 1],
                    ":",
                    color=CLASS_COLOURS.get(log.obstacle_kinds[j], "#777"),
                    lw=1,
                )
    ax.plot(path_m[:, 0], path_m[:, 1], "--", color="black", lw=1, label="global path")
    speed = log.speeds_m_s()
    vmax = max(float(speed.max()) if speed.size else 1.0, 1e-3)
    line = None
    for i in range(log.pos_m.shape[1]):
        xy = log.pos_m[:, i, :2]
        if len(xy) < 2:
            continue
        segs = np.stack([xy[:-1], xy[1:]], axis=1)
        line = LineCollection(
            segs, cmap="viridis", norm=plt.Normalize(0, vmax), linewidths=3.0 if i == 0 else 1.6
        )
        line.set_array(0.5 * (speed[:-1, i] + speed[1:, i]))
        ax.add_collection(line)
        ax.plot(*xy[-1], DRONE_MARKERS[i % len(DRONE_MARKERS)], color="black", ms=4)
    ax.plot(*scenario.start_m, "o", color="green", ms=8, label="start")
    ax.plot(*scenario.goal_m, "*", color="red", ms=12, label="goal")
    if line is not None:
        fig.colorbar(line, ax=ax, label="speed (m/s)")
    ax.legend(loc="upper left", fontsize=7)
    ax.set_title(f"{scenario.name}: leader (thick) and followers")
    fig.tight_layout()
    fig.savefig(out_path)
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
    fig.savefig(out_path)
    plt.close(fig)
    return out_path


def write_animation(
    log: FlightLog,
    scenario: Scenario,
    path_m: np.ndarray,
    out_path: str | Path,
    max_frames: int = 60,
    fps: int = 12,
) -> Path:
    """A small GIF of the flight: obstacles move, drones leave trails; at most ``max_frames`` frames.

    The scene is drawn once; each frame only moves the artists, which keeps a 60-frame GIF to about a second.
    """
    import imageio.v2 as imageio

    out_path = Path(out_path)
    steps = max(log.num_steps, 1)
    frames_idx = np.unique(np.linspace(0, steps - 1, min(max_frames, steps)).round().astype(int))
    fig, ax = plt.subplots(figsize=(3.6, 3.6), dpi=70)
    _scene_axes(ax, scenario)
    ax.plot(path_m[:, 0], path_m[:, 1], "--", color="black", lw=0.6)
    ax.plot(*scenario.goal_m, "*", color="red", ms=8)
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
    trails = [ax.plot([], [], "-", lw=1.0, color="C0" if i == 0 else "C1")[0] for i in range(n)]
    dots = [ax.plot([], [], "o", ms=4, color="C0" if i == 0 else "C1")[0] for i in range(n)]
    title = ax.set_title("", fontsize=8)
    fig.tight_layout()
    images = []
    for k in frames_idx:
        if log.num_steps:
            for j, obstacle in enumerate(scenario.obstacles):
                dx = log.obstacle_xy_m[k, j] - (obstacle.x_m, obstacle.y_m)
                for patch, base in zip(patches[j], offsets[j], strict=True):
                    _move_patch(patch, base, dx)
            for i in range(n):
                trails[i].set_data(log.pos_m[: k + 1, i, 0], log.pos_m[: k + 1, i, 1])
                dots[i].set_data([log.pos_m[k, i, 0]], [log.pos_m[k, i, 1]])
            title.set_text(f"t = {log.t_s[k]:.1f} s")
        fig.canvas.draw()
        images.append(np.asarray(fig.canvas.buffer_rgba())[..., :3].copy())
    plt.close(fig)
    imageio.mimsave(out_path, images, duration=1.0 / fps, loop=0)
    return out_path


def _patch_xy(patch) -> np.ndarray:
    return np.array(patch.center) if isinstance(patch, Circle) else patch.get_xy().copy()


def _move_patch(patch, base: np.ndarray, dx: np.ndarray) -> None:
    if isinstance(patch, Circle):
        patch.set_center(tuple(base + dx))
    else:
        patch.set_xy(base + dx)
