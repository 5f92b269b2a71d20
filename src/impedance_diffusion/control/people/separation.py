"""Speed and separation monitoring around people, in the spirit of ISO/TS 15066.

A drone closing on a person at the relative speed ``v_rel`` (its own velocity component towards the person's
footprint plus the person's ``v_h`` towards the drone) needs the protective separation

``S = v_rel t_r + v_rel^2 / (2 a) + v_h t_r + C + r``

to stop short of them: the gap keeps closing at ``v_rel`` for the drone's reaction time ``t_r`` (its
tracking lag), the drone brakes the closing speed at ``a`` (``DroneModel.braking_m_s2``), the person walks on
for the reaction, and the drone keeps the person's hard minimum clearance ``C`` (Table I's
``min_clearance_m``, 0.30 m for people; surface to surface, so ``r``, the drone's radius, more from its
centre). Every step the position setpoint of every drone, read as the velocity it asks over the tracking lag,
keeps its approach speed towards each person at most ``v_rel - v_h`` with ``S(v_rel) = d`` (``d``: the centre's
distance from the footprint; the one limiter's projection onto every person's bound at once,
:func:`~impedance_diffusion.control.approach.nearest_within_bounds`),
lowered by the drone's own approach speed above that bound (its momentum is braked, not only the command).
Where the person walks at the drone the bound falls below zero and the drone gives way at their speed; inside
``C + r`` it is also sent away at ``(C + r - d) / t_r``. Moving away, and passing beside a person, are never
limited.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from impedance_diffusion.control.apf import STOPPING_MARGIN_M, LeaderCommand
from impedance_diffusion.control.approach import approach_speed_m_s, nearest_within_bounds
from impedance_diffusion.control.braking import allowed_approach_speed_m_s
from impedance_diffusion.control.drone import DroneModel
from impedance_diffusion.control.followers.stages import FollowerStep, TargetProjection
from impedance_diffusion.control.leader.stages import LeaderStep
from impedance_diffusion.control.obstacles import ObstacleTable
from impedance_diffusion.control.view import StepView


def protective_bound_m_s(
    dist_m: np.ndarray, person_speed_m_s: np.ndarray, keep_m: np.ndarray, drone: DroneModel
) -> np.ndarray:
    """(P,) largest approach speed towards each person that stops outside their protective distance.

    Args:
        dist_m: (P,) distances of the drone's centre from each person's footprint.
        person_speed_m_s: (P,) each person's speed towards the drone (below zero: walking away, counted 0).
        keep_m: (P,) distance the drone's centre keeps from each footprint (``C + r``).
        drone: reaction time (``tracking_lag_s``) and braking deceleration.

    Returns:
        (P,) the drone's bound ``v_rel - v_h`` with ``S(v_rel) = d`` (see the module docstring); below zero
        where the person closes in faster than that, and inside ``keep_m``.
    """
    t_r, a = drone.tracking_lag_s, drone.braking_m_s2
    v_h = np.maximum(np.asarray(person_speed_m_s, float).reshape(-1), 0.0)
    d = np.asarray(dist_m, float).reshape(-1)
    keep = np.asarray(keep_m, float).reshape(-1)
    closing = allowed_approach_speed_m_s(d, a, keep + v_h * t_r, t_r)
    return closing - v_h - np.maximum(keep - d, 0.0) / t_r


class SeparationMonitor:
    """The protective separation of N drones from the table's people (``soft`` obstacles).

    Args:
        table: the obstacle table (which obstacles are people, their hard clearances).
        drone: the drone model.
    """

    def __init__(self, table: ObstacleTable, drone: DroneModel) -> None:
        self.drone = drone
        self.people = np.flatnonzero(table.soft)
        self.keep_m = table.hard_clearance_m[self.people] + drone.radius_m

    @property
    def active(self) -> bool:
        return self.people.size > 0

    def bounds(
        self, view: StepView, vel_xy_m_s: np.ndarray, dist_m: np.ndarray, normal: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(D, O, 2) normals and (D, O) approach bounds of D drones towards the O obstacles, and (O,) which
        are people: a person's is the protective bound, a hard obstacle's the braking check's (stop
        ``apf.STOPPING_MARGIN_M`` short of it), both lowered by the drone's own approach above them.

        Args:
            view: this step's view (the people's tracked velocities).
            vel_xy_m_s: (D, 2) the drones' measured velocities.
            dist_m, normal: (D, O) distances and (D, O, 2) outward normals at the drones.
        """
        t_r, a = self.drone.tracking_lag_s, self.drone.braking_m_s2
        n = np.asarray(normal, float)[..., :2]  # (D, O, 2)
        d = np.asarray(dist_m, float)
        # (D, O) each obstacle's speed towards each drone
        towards = (view.obstacle_velocity_m_s[None] * n).sum(axis=2)
        bound = allowed_approach_speed_m_s(d.reshape(-1), a, STOPPING_MARGIN_M, t_r).reshape(d.shape)
        for j in range(d.shape[0]):
            bound[j, self.people] = protective_bound_m_s(
                d[j, self.people], towards[j, self.people], self.keep_m, self.drone
            )
        own = approach_speed_m_s(np.asarray(vel_xy_m_s, float)[:, None, :2], n)
        is_person = np.zeros(d.shape[1], bool)
        is_person[self.people] = True
        return n, bound - np.maximum(own - bound, 0.0), is_person

    def limit(
        self,
        view: StepView,
        pos_xy_m: np.ndarray,
        vel_xy_m_s: np.ndarray,
        setpoints_xy_m: np.ndarray,
        dist_m: np.ndarray,
        normal: np.ndarray,
        with_hard: bool = False,
    ) -> np.ndarray:
        """(D, 2) setpoints whose asked approach speed (the step to the setpoint over the tracking lag)
        towards each person is within its bound (:meth:`bounds`; ``pos_xy_m``: (D, 2) measured positions).
        A setpoint within every person's bound is kept as it is; one that is not is moved to the nearest
        within the people's bounds, with ``with_hard`` the hard obstacles' too (the leader: held back from a
        person, never onto a chair; the followers' targets get the drones' separation after this)."""
        lag = self.drone.tracking_lag_s
        n, bound, is_person = self.bounds(view, vel_xy_m_s, dist_m, normal)
        out = np.array(setpoints_xy_m, float)[:, :2]
        for j in range(out.shape[0]):
            asked = (out[j] - pos_xy_m[j, :2]) / lag
            if (approach_speed_m_s(asked[None], n[j, is_person]) <= bound[j, is_person] + 1e-9).all():
                continue
            keep = slice(None) if with_hard else is_person
            out[j] = pos_xy_m[j, :2] + nearest_within_bounds(asked, n[j, keep], bound[j, keep]) * lag
        return out


class LeaderSeparation:
    """The leader's setpoint within the protective separation from people; where it is held back, the
    leader's reference and command are held back with it (a reference running ahead would pull it on)."""

    def __init__(self, monitor: SeparationMonitor, leader: LeaderCommand) -> None:
        self.monitor, self.leader = monitor, leader

    def apply(self, view: StepView, command: LeaderStep) -> LeaderStep:
        sp = np.asarray(command.setpoint_xy_m, float)[:2]
        held = self.monitor.limit(
            view,
            view.pos_m[:1, :2],
            view.vel_m_s[:1, :2],
            sp[None],
            view.leader_dist_m[None],
            view.leader_normal[None],
            with_hard=True,
        )[0]
        if np.array_equal(held, sp):
            return command
        n, bound, _ = self.monitor.bounds(
            view, view.vel_m_s[:1, :2], view.leader_dist_m[None], view.leader_normal[None]
        )
        self.leader.hold_at(held, nearest_within_bounds(self.leader.velocity_m_s, n[0], bound[0]))
        return replace(command, setpoint_xy_m=held)


class FollowerSeparation:
    """Each follower's target within the protective separation from people; where targets were held back,
    the drones' separation again (two held targets must not meet) and the bound once more (the separation
    from people has the last word)."""

    def __init__(self, monitor: SeparationMonitor, project: TargetProjection) -> None:
        self.monitor, self.project = monitor, project

    def apply(self, view: StepView, command: FollowerStep) -> FollowerStep:
        if command.xy_m is None or command.xy_m.shape[0] == 0:
            return command
        held = self._limit(view, command.xy_m)
        if np.array_equal(held, command.xy_m):
            return command
        return replace(command, xy_m=self._limit(view, self.project.separate(held, view, command)))

    def _limit(self, view: StepView, xy_m: np.ndarray) -> np.ndarray:
        f = slice(1, None)
        return self.monitor.limit(
            view, view.pos_m[f, :2], view.vel_m_s[f, :2], xy_m, view.followers_dist_m, view.followers_normal
        )
