"""The followers' stages: formation links and impedance, slot targets, the obstacle push, goal slots, the
safety projections and the escape along a grid path.

Between :class:`GoalSlots` and :class:`SafetyProjection`, and after :class:`Escape`, the people stages act
on the targets (:mod:`~impedance_diffusion.control.people.stages`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from impedance_diffusion.control.followers.escape import FollowerEscape
from impedance_diffusion.control.followers.slot_assignment import SlotAssignment, rest_deflection_m
from impedance_diffusion.control.formation import (
    PAIR_REPULSION_GAIN,
    FormationConfig,
    FormationImpedance,
    SeparationFilter,
    enforce_separation,
    formation_offsets_m,
)
from impedance_diffusion.control.hysteresis import HysteresisSwitch
from impedance_diffusion.control.obstacle_impedance import (
    ObstacleImpedance,
    ObstacleImpedanceConfig,
    keep_clear,
)
from impedance_diffusion.control.obstacles import ObstacleTable
from impedance_diffusion.control.route import Route
from impedance_diffusion.control.view import StepView

#: Alternations of the drone-separation and obstacle-clearance projections of the follower targets (obstacle
#: clearance last).
SAFETY_ROUNDS = 2


@dataclass(frozen=True)
class FollowerStep:
    """The followers' targets as their chain builds them (F followers, O obstacles).

    Attributes:
        leader_setpoint_m: (3,) the leader's setpoint of this step.
        lag_lead_m: (2,) how far the leader's setpoint, and so every target on the formation circle around it,
            leads the drone that flies it: the leader's velocity command times the drones' tracking lag, m
            (None: no lead is known; read as none).
        yielding: (F,) bool, a follower's target is a yield to a person (kept from the last step until the
            yield stage decides again).
        links: (F, 3) each follower's formation link ``[m, k, d]``.
        human_mode: (F,) bool, the link is a soft obstacle's.
        formation_m: (F, 3) ``beta z``, the formation impedance's displacement.
        separation_m: formation radius R.
        angles_rad: (F,) formation angles in use (turned clear of the walkers' lanes near the goal).
        targets_m: (F, 3) the slots ``x_L + beta z + r_j`` before the obstacle push.
        pair_separation_m: (F, F) separation each pair of followers keeps.
        xy_m: (F, 2) the targets so far.
        wanted_xy_m: (F, 2) the targets before the safety projections.
        slot_offset_m: (F, 2) the targets' offset from the paper's slot, reported as the deflection.
        pair_deflection_m: (F, O) magnitude of each follower--obstacle push.
        off_formation: (F,) bool, the target is not carried with the leader: a goal slot or an escape's
            carrot (a yield is in ``yielding``); None: none is.
    """

    leader_setpoint_m: np.ndarray
    yielding: np.ndarray
    lag_lead_m: np.ndarray | None = None
    links: np.ndarray | None = None
    human_mode: np.ndarray | None = None
    formation_m: np.ndarray | None = None
    separation_m: float = 0.0
    angles_rad: np.ndarray | None = None
    targets_m: np.ndarray | None = None
    pair_separation_m: np.ndarray | None = None
    xy_m: np.ndarray | None = None
    wanted_xy_m: np.ndarray | None = None
    slot_offset_m: np.ndarray | None = None
    pair_deflection_m: np.ndarray | None = None
    off_formation: np.ndarray | None = None


class FormationLinks:
    """Each follower's link: the active class's hard set or, while its hysteresis flag is on, the link of
    the nearest soft obstacle's class."""

    def __init__(self, table: ObstacleTable, hysteresis: HysteresisSwitch) -> None:
        self.table, self.hysteresis = table, hysteresis
        self.soft_idx = np.flatnonzero(table.soft)

    def apply(self, view: StepView, command: FollowerStep) -> FollowerStep:
        links = np.broadcast_to(view.active.hard_link, (view.num_followers, 3)).copy()
        if self.soft_idx.size:
            soft_dist = view.followers_dist_m[:, self.soft_idx]
            human = self.hysteresis.update(soft_dist.min(axis=1))
            nearest_soft = self.soft_idx[np.argmin(soft_dist, axis=1)]
            links[human] = self.table.drone_drone[nearest_soft[human]]
        else:
            human = self.hysteresis.update(np.full(view.num_followers, np.inf))
        return replace(command, links=links, human_mode=human)


class FormationDynamics:
    """The formation impedance driven by the leader's velocity, and the radius R moving to the active
    class's separation (at least the smallest radius the slots allow)."""

    def __init__(
        self, impedance: FormationImpedance, separation: SeparationFilter, min_radius_m: float, dt_s: float
    ) -> None:
        self.impedance, self.separation, self.min_radius_m, self.dt_s = (
            impedance,
            separation,
            min_radius_m,
            dt_s,
        )

    def apply(self, view: StepView, command: FollowerStep) -> FollowerStep:
        links = command.links
        bz = self.impedance.step(view.leader_velocity_m_s, links[:, 0], links[:, 1], links[:, 2], self.dt_s)
        sep = self.separation.update(max(view.active.separation_m, self.min_radius_m), self.dt_s)
        return replace(command, formation_m=bz, separation_m=sep)


class FormationTargets:
    """The slots ``x_L + beta z + r_j`` on the formation circle around the leader's setpoint ``x_L`` (its
    measured position plus the velocity lead, so followers and leader share the drone's tracking lag and the
    flown offset is ``beta z + r_j``) and the separation each pair keeps (0.8 of the slots' spacing, at most
    the minimum)."""

    def __init__(self, angles_rad: np.ndarray, config: FormationConfig) -> None:
        self.angles_rad, self.config = angles_rad, config
        unit = formation_offsets_m(angles_rad, 1.0)[:, :2]
        self.slot_gap = np.linalg.norm(unit[:, None, :] - unit[None, :, :], axis=2)  # (F, F) / R

    def apply(self, view: StepView, command: FollowerStep) -> FollowerStep:
        sep = command.separation_m
        angles = self.angles_rad if command.angles_rad is None else command.angles_rad
        anchor = command.leader_setpoint_m
        turned = formation_offsets_m(angles, sep) - formation_offsets_m(self.angles_rad, sep)  # (F, 3)
        targets = anchor + command.formation_m + formation_offsets_m(angles, sep)
        slot_gap = self.slot_gap
        if turned.any():  # the formation turns at the goal: its slots and their spacing
            unit = formation_offsets_m(angles, 1.0)[:, :2]
            slot_gap = np.linalg.norm(unit[:, None, :] - unit[None, :, :], axis=2)
        pair_sep = np.minimum(self.config.min_separation_m, 0.8 * sep * slot_gap)
        return replace(
            command,
            angles_rad=angles,
            targets_m=targets,
            pair_separation_m=pair_sep,
            slot_offset_m=turned[:, :2],
        )


class ObstacleDeflection:
    """The drone--obstacle impedance pushes each target off the obstacles.

    Two settings of ``ObstacleImpedanceConfig`` bring the push in line with the drone that flies the target
    about one tracking lag late (``tracking_lag_s``, 0.45 s):

    * ``at_flown_slot``: the push of an obstacle standing still is evaluated where the follower's drone flies
      its target, the target less ``FollowerStep.lag_lead_m``, not at the target (the paper's ``x_j``). The
      targets ride on the leader's setpoint, which leads the drones by their tracking lag (about 0.45 m at
      1 m/s); evaluated at the target, the push starts and ends that far ahead of the drone, and a follower
      whose slot enters a deflection radius before the drone does is pushed off its slot while still outside
      the radius. A walker's push is still evaluated at the target: by the time the drone is there, the walker
      has moved on too, and the push one tracking lag ahead keeps the followers farther from walkers (at the
      flown slot, the smallest person gap of the P1 campaign's walker runs fell from 0.181 to 0.161 m);
    * ``lead_return``: a push that shrinks (the slot leaving the region) is sent as it will be one tracking
      lag later, its magnitude less ``tracking_lag_s`` times its rate of decrease (at least 0), so the drone is
      back on its slot as the push ends instead of trailing it out past the edge of the radius. A growing push
      is sent as it is (led, it would push the drone before it reaches the radius).

    Args:
        impedance: the drone--obstacle impedance of the F followers.
        dt_s: control period, s.
        tracking_lag_s: the drones' tracking lag, s (``DroneModel.tracking_lag_s``; ``lead_return``'s lead).
    """

    def __init__(self, impedance: ObstacleImpedance, dt_s: float, tracking_lag_s: float = 0.0) -> None:
        self.impedance, self.dt_s, self.tracking_lag_s = impedance, dt_s, float(tracking_lag_s)
        self._last_size_m = np.zeros(impedance.history.samples.shape[0])  # (F,) |u| of the last step

    def reset(self) -> None:
        self._last_size_m[:] = 0.0

    def apply(self, view: StepView, command: FollowerStep) -> FollowerStep:
        config = self.impedance.config
        targets = command.targets_m[:, :2]
        t_dist, t_normal = view.query(targets)  # (F, O), (F, O, 2)
        if config.at_flown_slot and command.lag_lead_m is not None:
            flown_dist, flown_normal = view.query(targets - command.lag_lead_m[None, :2])
            still = ~view.walking[None, :]  # walkers: at the targets, one tracking lag ahead, as they move on
            t_dist = np.where(still, flown_dist, t_dist)
            t_normal = np.where(still[..., None], flown_normal, t_normal)
        deflection = self.impedance.step(t_dist, t_normal, self.dt_s)
        push = deflection.displacement_m
        if config.lead_return and self.tracking_lag_s > 0.0:
            size = np.linalg.norm(push, axis=1)
            rate = (size - self._last_size_m) / self.dt_s  # (F,) m/s, < 0 while the push shrinks
            self._last_size_m = size
            shrinking = (rate < 0.0) & (size > 1e-9)
            led = np.clip(1.0 + self.tracking_lag_s * rate / np.maximum(size, 1e-9), 0.0, 1.0)
            push = push * np.where(shrinking, led, 1.0)[:, None]
        return replace(
            command,
            xy_m=command.targets_m[:, :2] + push,
            slot_offset_m=push + command.slot_offset_m,
            pair_deflection_m=deflection.pair_displacement_m,
        )


class GoalSlots:
    """Once the leader is at the goal, free slots there assigned to the followers jointly and kept clear of
    the walkers' known lanes (:mod:`~impedance_diffusion.control.followers.slot_assignment`)."""

    def __init__(
        self,
        assignment: SlotAssignment,
        route: Route,
        impedance: ObstacleImpedance,
        angles_rad: np.ndarray,
        lane_distance,
        min_separation_m: float,
        dt_s: float,
    ) -> None:
        self.assignment, self.route, self.impedance = assignment, route, impedance
        self.unit = formation_offsets_m(angles_rad, 1.0)[:, :2]  # the paper's slots per metre of R
        self.lane_distance, self.min_separation_m, self.dt_s = lane_distance, min_separation_m, dt_s

    def apply(self, view: StepView, command: FollowerStep) -> FollowerStep:
        a = self.assignment
        if not (a.active and (view.goal_reached or a.latched)):
            return command
        sep, pos = command.separation_m, view.pos_m
        if not a.latched:
            goal = self.route.goal_m
            circle = goal[None, :] + sep * formation_offsets_m(command.angles_rad, 1.0)[:, :2]
            wanted = circle
            if view.field.num_obstacles:
                dist, normal = view.query(circle)
                imp = self.impedance
                wanted = circle + rest_deflection_m(
                    dist,
                    normal,
                    imp.d_def,
                    imp.m,
                    imp.k,
                    imp.config.horizon_s or self.dt_s,
                    imp.config.cap_at_penetration,
                )
            slots = a.latch(
                goal, wanted, pos[1:, :2], view.centres_m, self.lane_distance(view.t_s), view.walking
            )
        else:
            slots = a.update(pos[1:, :2])
        gap = np.linalg.norm(slots[:, None, :] - slots[None, :, :], axis=2)
        return replace(
            command,
            xy_m=slots,
            slot_offset_m=slots - (pos[0, :2][None, :] + sep * self.unit),
            pair_separation_m=np.minimum(self.min_separation_m, 0.8 * gap),
            off_formation=np.ones(slots.shape[0], dtype=bool),
        )


class TargetProjection:
    """The safety projections of the targets, alternated ``rounds`` times: the drones' separation, then the
    clearance from the obstacles, their look-ahead positions and the walls (which has the last word).

    Args:
        formation, impedance: the settings of the separation projection and of the slide around obstacles.
        clearance_m: the targets' clearance from every obstacle surface and wall, m (``Clearances.obstacle_m``;
            0 turns the clearance projection off).
        num_obstacles: O.
        keep_m: (O,) optional larger clearance per obstacle, m (drone centre to surface; a person's protective
            separation), kept while the obstacle stands still; where smaller, and from walkers (whom the
            people layer's yields keep their separation from, by prediction), ``clearance_m`` is kept.
        rounds: alternations of the two projections.
    """

    def __init__(
        self,
        formation: FormationConfig,
        impedance: ObstacleImpedanceConfig,
        clearance_m: float,
        num_obstacles: int,
        keep_m: np.ndarray | None = None,
        rounds: int = SAFETY_ROUNDS,
    ) -> None:
        self.formation, self.impedance, self.clearance_m = formation, impedance, clearance_m
        self.num_obstacles, self.rounds = num_obstacles, rounds
        per = np.full(num_obstacles, float(clearance_m))
        if keep_m is not None and clearance_m > 0.0:
            per = np.maximum(per, np.asarray(keep_m, float).reshape(num_obstacles))
        self.obstacle_clearance_m = per
        self._raised = bool((per > clearance_m).any())

    def clearances_m(self, view: StepView) -> np.ndarray:
        """(K,) clearance of each of the followers' K constraints (``view.follower_obstacle_index``): its
        obstacle's while that obstacle stands still, else (a walker, a wall) ``clearance_m``."""
        index = view.follower_obstacle_index
        if not self.num_obstacles:
            return np.full(index.shape, float(self.clearance_m))
        keep = np.where(view.walking, float(self.clearance_m), self.obstacle_clearance_m)
        return np.where(index >= 0, keep[np.maximum(index, 0)], float(self.clearance_m))

    def __call__(self, xy: np.ndarray, view: StepView, command: FollowerStep) -> np.ndarray:
        f, imp = self.formation, self.impedance
        clearance = self.clearances_m(view)
        for _ in range(self.rounds):
            xy = enforce_separation(
                xy,
                view.followers_xy_m,
                view.leader_xy_m,
                command.leader_setpoint_m[:2],
                f.min_separation_m,
                pair_separation_m=command.pair_separation_m,
                slide_cap_m=imp.escape_slide_m,
                repulsion_gain=PAIR_REPULSION_GAIN,
            )
            xy = keep_clear(
                xy,
                view.followers_xy_m,
                view.follower_dist_m,
                view.follower_normal,
                clearance,
                iterations=16,
                slide=self._slidable(xy, view),
                slide_cap_m=imp.escape_slide_m,
                fallback_clearance_m=self.clearance_m if self._raised else None,
            )
        return xy

    def _slidable(self, targets_xy_m: np.ndarray, view: StepView) -> np.ndarray:
        """(F, K) bool: follower j may go around obstacle k, as its target is clear of that obstacle.

        Only the obstacles now (the first O of the K constraints) qualify; look-ahead positions and walls
        never do, so a slot outside the arena or inside an obstacle is not chased around it.
        """
        out = np.zeros((targets_xy_m.shape[0], view.follower_dist_m.shape[1]), bool)
        if self.num_obstacles and self.impedance.escape_slide_m > 0.0:
            dist, _ = view.query(targets_xy_m)
            out[:, : self.num_obstacles] = dist >= self.obstacle_clearance_m
        return out


class SafetyProjection:
    """The targets after the safety projections (the targets before them are kept for :class:`Escape`)."""

    def __init__(self, project: TargetProjection) -> None:
        self.project = project

    def apply(self, view: StepView, command: FollowerStep) -> FollowerStep:
        wanted = command.xy_m
        return replace(command, wanted_xy_m=wanted, xy_m=self.project(wanted, view, command))


class Escape:
    """A follower whose projected target stays away from the wanted one for a while takes a grid path around
    the obstacle or the leader in its way (:mod:`~impedance_diffusion.control.followers.escape`)."""

    def __init__(self, escape: FollowerEscape, project: TargetProjection) -> None:
        self.escape, self.project = escape, project

    def apply(self, view: StepView, command: FollowerStep) -> FollowerStep:
        detour = self.escape.update(
            command.wanted_xy_m,
            command.xy_m,
            view.followers_xy_m,
            view.centres_m,
            view.leader_xy_m,
            view.walking,
        )
        if detour is None:
            return command
        off = (
            self.escape.escaping
            if command.off_formation is None
            else command.off_formation | self.escape.escaping
        )
        return replace(command, xy_m=self.project(detour, view, command), off_formation=off.copy())
