"""
When a surfacing mission ends, and how: the rules a mission host applies to its odometry.

A :class:`MissionMonitor` watches one mission from its first plan: every odometry goes to
:meth:`~MissionMonitor.measured`, which answers with the :class:`MissionOutcome` once the
mission is over (surfaced on or off target, diverged, timed out); a host's watchdog asks
:meth:`~MissionMonitor.odometry_lost`.  The give-up time follows the plan in force: a
replanned mission that surfaces later than first planned is not cut short.  No ROS here:
``planner_node``'s Surface action hosts it (:mod:`auv_bangbang.ros.surface_server`).
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np


__all__ = ['MissionMonitor', 'MissionOutcome', 'OUTCOMES', 'MAX_MISSION_PITCH_DEG']

#: the outcome codes, in the order of the Surface action's result constants
OUTCOMES = (
    'surfaced',
    'no plan',
    'off target',
    'diverged',
    'odometry lost',
    'timed out',
    'canceled',
    'aborted',
)
#: |pitch| (deg) beyond which a mission has diverged (no plan starts there either)
MAX_MISSION_PITCH_DEG = 60.0


@dataclass(frozen=True)
class MissionOutcome:
    """How a mission ended: ``code`` (one of :data:`OUTCOMES`) and ``text`` (the reason)."""

    code: str
    text: str
    surfacing_time: float = math.nan  # s from the first plan's stamp
    pitch_at_surface_deg: float = math.nan

    @property
    def succeeded(self) -> bool:
        return self.code == 'surfaced'

    @property
    def surfaced(self) -> bool:
        return self.code in ('surfaced', 'off target')

    @property
    def index(self) -> int:
        """Return the code's number (the Surface action's result constant)."""
        return OUTCOMES.index(self.code)


class MissionMonitor:
    """
    One mission's end conditions, from the first plan at ``stamp`` (s).

    ``target_pitch_deg`` and ``pitch_tolerance_deg``: a surfacing within the tolerance is a
    success, outside it ``off target``; ``surface_depth`` (m): at or above it the vehicle has
    surfaced; the mission times out ``give_up_factor`` times the planned duration of the plan
    in force plus ``give_up_margin`` s after ``stamp``; ``odom_timeout`` (s of the host's
    clock) without odometry loses it, counted from ``clock`` (the host's clock at the start).
    """

    def __init__(
        self,
        stamp: float,
        planned_surfacing: float,
        target_pitch_deg: float,
        pitch_tolerance_deg: float = 2.0,
        surface_depth: float = 0.0,
        give_up_factor: float = 2.0,
        give_up_margin: float = 10.0,
        odom_timeout: float = 3.0,
        clock: Optional[float] = None,
    ):
        values = (stamp, planned_surfacing, target_pitch_deg, pitch_tolerance_deg, surface_depth)
        if not all(math.isfinite(v) for v in values):
            raise ValueError(f'a mission needs finite stamps and targets, got {values}')
        if not (give_up_factor >= 1.0 and give_up_margin >= 0.0 and odom_timeout > 0.0):
            raise ValueError('give_up_factor >= 1, give_up_margin >= 0, odom_timeout > 0')
        self.stamp = float(stamp)
        self.first_planned = float(planned_surfacing) - self.stamp
        self.planned_surfacing = float(planned_surfacing)
        self.target_pitch_deg = float(target_pitch_deg)
        self.pitch_tolerance_deg = float(pitch_tolerance_deg)
        self.surface_depth = float(surface_depth)
        self.give_up_factor = float(give_up_factor)
        self.give_up_margin = float(give_up_margin)
        self.odom_timeout = float(odom_timeout)
        self.last_odometry = clock  # host clock (s) of the latest odometry
        self.latest: Optional[tuple] = None  # (stamp s, state)
        self.next_feedback = self.stamp

    def plan_in_force(self, planned_surfacing: Optional[float]) -> None:
        """Take the surfacing stamp (s) of a new plan in force (a replan)."""
        if planned_surfacing is not None and math.isfinite(planned_surfacing):
            self.planned_surfacing = float(planned_surfacing)

    @property
    def give_up(self) -> float:
        """Return the stamp (s) at which the mission times out."""
        planned = max(self.planned_surfacing - self.stamp, self.first_planned)
        return self.stamp + self.give_up_factor * planned + self.give_up_margin

    def time_to_go(self, stamp: float) -> float:
        """Return the planned time (s) from ``stamp`` to the surfacing of the plan in force."""
        return max(self.planned_surfacing - stamp, 0.0)

    def measured(self, stamp: float, state, clock: float) -> Optional[MissionOutcome]:
        """
        Take odometry ``state`` [u, w, q, theta, x, z] at ``stamp`` (s), received at ``clock``.

        Returns the outcome once the mission is over, else None.
        """
        self.last_odometry = float(clock)
        state = np.asarray(state, dtype=float)
        if not (math.isfinite(stamp) and np.all(np.isfinite(state))):
            return MissionOutcome('diverged', f'non-finite odometry at t = {stamp}')
        self.latest = (float(stamp), state)
        pitch_deg = math.degrees(float(state[3]))
        elapsed = stamp - self.stamp
        if state[5] <= self.surface_depth:
            error = pitch_deg - self.target_pitch_deg
            if abs(error) <= self.pitch_tolerance_deg:
                return MissionOutcome(
                    'surfaced',
                    f'surfaced at {elapsed:.3f} s, pitch {pitch_deg:.2f} deg',
                    elapsed,
                    pitch_deg,
                )
            return MissionOutcome(
                'off target',
                f'surfaced at {elapsed:.3f} s with pitch {pitch_deg:.2f} deg, {error:+.2f} deg '
                f'from the target (tolerance {self.pitch_tolerance_deg:g})',
                elapsed,
                pitch_deg,
            )
        if abs(pitch_deg) >= MAX_MISSION_PITCH_DEG:
            return MissionOutcome(
                'diverged',
                f'pitch {pitch_deg:.1f} deg at t = {elapsed:.2f} s, beyond '
                f'{MAX_MISSION_PITCH_DEG:g} deg',
            )
        if stamp > self.give_up:
            return MissionOutcome(
                'timed out',
                f'not surfaced {elapsed:.1f} s after the plan started (the plan in force '
                f'surfaces at {self.planned_surfacing - self.stamp:.1f} s; depth '
                f'{state[5]:.2f} m)',
            )
        return None

    def odometry_lost(self, clock: float) -> Optional[MissionOutcome]:
        """Return the outcome if no odometry came for ``odom_timeout`` s up to ``clock``."""
        last = self.last_odometry
        if last is not None and clock - last > self.odom_timeout:
            return MissionOutcome(
                'odometry lost', f'no odometry for {clock - last:.1f} s (the mission is dropped)'
            )
        return None

    def feedback_due(self) -> bool:
        """Return whether a feedback is due (one a second of mission time, from the start)."""
        if self.latest is None or self.latest[0] < self.next_feedback - 1e-6:
            return False
        self.next_feedback += math.floor(self.latest[0] - self.next_feedback + 1e-6) + 1.0
        return True
