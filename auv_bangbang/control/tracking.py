"""
Plan tracking: the controller ``pid_node`` hosts and the offline mission loop steps.

:class:`PitchTracker` holds the plan in force (the pitch profile and the fin schedule, paired by
their stamps), the :class:`~auv_bangbang.control.pid.PitchPID`, and the rules of when the fin is
idle (no odometry, stale odometry, no plan, surfaced, before or after the plan).  It knows no ROS:
times are seconds of the mission clock (simulated time on the nodes), angles radians.

With ``pitch_filter_tau`` > 0 the controller sees a filtered pitch, not the measured one: a
complementary filter that integrates the measured pitch rate (a gyro, quiet and unbiased over
seconds) and pulls the result towards the measured pitch (an AHRS angle, noisier) with that time
constant.  Its estimate has no lag from the filter, so noise-free it is the measured pitch to
within the rate's integration error (trapezoidal, O(dt^3)); the default odometry noise (0.2 deg
of pitch, 0.1 deg/s of rate at 20 Hz) reaches the fin about 4.5 times weaker at 0.5 s.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Optional

import numpy as np

from .pid import held_fin, MODES, PitchPID, scheduled_fin


__all__ = ['TrackerSettings', 'PitchTracker']


@dataclass
class TrackerSettings:
    """``pid_node``'s controller parameters (SI, radians; angles given in degrees where named)."""

    mode: str = 'pid'
    kp: float = 0.0
    ki: float = 0.0
    kd: float = 0.0
    reference_rate: bool = True
    derivative_tau: float = 0.0
    fin_limit_deg: float = 7.0
    idle_fin_deg: float = 0.0
    control_rate: float = 20.0
    odom_timeout: float = 0.5
    surface_depth: float = 0.0
    average_feedforward: bool = True  # the schedule's mean over the hold, not its value now
    pitch_filter_tau: float = 0.0  # s, the complementary pitch filter's (0: the raw pitch)

    def __post_init__(self):
        if self.mode not in MODES:
            raise ValueError(f'mode must be one of {MODES}, got {self.mode!r}')
        if not (math.isfinite(self.pitch_filter_tau) and 0.0 <= self.pitch_filter_tau <= 60.0):
            raise ValueError(
                f'pitch_filter_tau must be in [0, 60] s (0: none), got {self.pitch_filter_tau}'
            )
        if abs(self.idle_fin_deg) > self.fin_limit_deg:
            raise ValueError('idle_fin_deg must be within the fin limit')


class PitchTracker:
    """Fin commands that track the newest plan; see the module docstring."""

    def __init__(self, settings: TrackerSettings):
        self.pid = PitchPID(0.0, 0.0, 0.0, 1.0)
        self.plan = None  # (stamp s, times s, pitch rad, pitch rate rad/s)
        self.schedule = None  # (stamp s, start times s, fins rad)
        self.complete = None  # the latest (plan, schedule) pair with matching stamps
        self.theta = None  # the pitch the controller uses (rad): measured, or filtered
        self.measured_theta = None  # last valid measured pitch (rad)
        self.pitch_rate = None  # last measured pitch rate (rad/s), None if not given
        self.depth = None
        self.odom_time = None  # time (s) of the last valid odometry
        self.last_tick = None
        self.state = 'waiting for a plan'
        self.error = float('nan')
        self.configure(settings)
        self.fin = self.idle_fin

    def configure(self, settings: TrackerSettings) -> None:
        """Apply new parameters; the controller's memory (integral, derivative history) is kept."""
        self.settings = settings
        self.pid.kp, self.pid.ki, self.pid.kd = settings.kp, settings.ki, settings.kd
        self.pid.limit = math.radians(settings.fin_limit_deg)
        self.pid.derivative_tau = settings.derivative_tau

    @property
    def idle_fin(self) -> float:
        return math.radians(self.settings.idle_fin_deg)

    # ---- inputs ---------------------------------------------------------------------------
    def set_plan(self, stamp: float, times, pitch) -> bool:
        """
        Take the pitch profile of a plan.

        Take the pitch profile of a plan starting at ``stamp`` (s): ``times`` (s from the stamp),
        ``pitch`` (rad).  Returns whether it replaced an earlier plan.
        """
        times = np.asarray(times, dtype=float)
        pitch = np.asarray(pitch, dtype=float)
        if times.size < 2 or not (np.all(np.isfinite(times)) and np.all(np.isfinite(pitch))):
            raise ValueError('a plan needs at least two finite samples')
        if not np.all(np.diff(times) > 0):
            raise ValueError("a plan's times must increase")
        replacing = self.plan is not None
        self.plan = (float(stamp), times, pitch, np.gradient(pitch, times))
        return replacing

    def withdraw(self) -> None:
        """Drop the plan (path and schedule): the fin goes idle from the next command."""
        self.plan = self.schedule = self.complete = None

    def set_schedule(self, stamp: float, starts, fins) -> None:
        """Take the fin schedule of a plan: arc start times (s from ``stamp``) and fins (rad)."""
        starts = np.asarray(starts, dtype=float)
        fins = np.asarray(fins, dtype=float)
        if starts.size == 0 or starts.size != fins.size or not np.all(np.isfinite(fins)):
            raise ValueError('a fin schedule needs one finite fin per arc start')
        self.schedule = (float(stamp), starts, fins)

    def measured(
        self, stamp: float, theta: float, depth: float, pitch_rate: Optional[float] = None
    ) -> None:
        """
        Take odometry at ``stamp`` (s): pitch (rad), depth (m), pitch rate (rad/s) if known.

        With ``pitch_filter_tau`` the controller's pitch is the complementary filter's (see the
        module docstring): restarted from the measurement after a gap longer than
        ``odom_timeout``, a stamp that goes back, or without a rate (a low-pass filter then).
        """
        values = (theta, depth, stamp) + (() if pitch_rate is None else (pitch_rate,))
        if not all(math.isfinite(v) for v in values):
            raise ValueError('odometry pitch, depth, pitch rate and stamp must be finite')
        theta, stamp = float(theta), float(stamp)
        rate = None if pitch_rate is None else float(pitch_rate)
        tau = self.settings.pitch_filter_tau
        dt = None if self.odom_time is None else stamp - self.odom_time
        if tau <= 0.0 or dt is None or dt < 0.0 or dt > self.settings.odom_timeout:
            self.theta = theta
        elif dt > 0.0:
            mean_rate = 0.0 if rate is None else rate
            if rate is not None and self.pitch_rate is not None:
                mean_rate = 0.5 * (rate + self.pitch_rate)
            predicted = self.theta + mean_rate * dt
            self.theta = predicted + dt / (tau + dt) * (theta - predicted)
        self.measured_theta, self.pitch_rate = theta, rate
        self.depth, self.odom_time = float(depth), stamp

    def wants_command(self) -> bool:
        """Return whether the newest odometry is not yet answered (control on odometry)."""
        return (
            self.last_tick is None
            or self.odom_time > self.last_tick + 1e-9
            or self.state != 'tracking'
        )

    # ---- control --------------------------------------------------------------------------
    def control(self, now: float) -> float:
        """Command the fin (rad) at ``now`` (s); update ``state`` (a text) and the controller."""
        fin, state = self._command(now)
        self.last_tick = now
        if state != 'tracking':
            self.pid.reset()  # a later start of tracking begins without stale history
        self.fin, self.state = fin, state
        return fin

    def _command(self, now: float):
        s = self.settings
        if self.odom_time is None:
            return self.idle_fin, 'waiting for odometry'
        if now - self.odom_time > s.odom_timeout:
            return self.idle_fin, f'failsafe: odometry {now - self.odom_time:.2f} s old'
        if self.plan is None:
            return self.idle_fin, 'waiting for a plan'
        if self.depth <= s.surface_depth:
            return self.idle_fin, 'surfaced'
        active = self._active_plan(s.mode)
        if active is None:
            return self.idle_fin, "waiting for the plan's fin schedule"
        (stamp, times, pitch, rate), schedule = active
        tau = now - stamp
        if tau < 0:
            return self.idle_fin, 'plan starts in the future'
        if tau > times[-1]:
            return self.idle_fin, 'plan complete'
        reference = float(np.interp(tau, times, pitch))
        reference_rate = float(np.interp(tau, times, rate)) if s.reference_rate else 0.0
        self.error = reference - self.theta
        feedforward = 0.0
        if s.mode != 'pid':
            _, starts, fins = schedule
            if s.average_feedforward:  # the fin with the schedule's impulse over the hold
                feedforward = float(held_fin(starts, fins, tau, 1.0 / s.control_rate))
            else:
                feedforward = float(scheduled_fin(starts, fins, tau))
        if s.mode == 'feedforward':
            limit = math.radians(s.fin_limit_deg)
            return min(max(feedforward, -limit), limit), 'tracking'
        dt = (
            now - self.last_tick
            if self.last_tick is not None and now > self.last_tick
            else 1.0 / s.control_rate
        )
        return self.pid.update(reference, self.theta, dt, feedforward, reference_rate), 'tracking'

    def _active_plan(self, mode) -> Optional[tuple]:
        """
        Return the (path, schedule) to follow.

        (path, schedule) to follow.  The feed-forward modes need both halves of one plan (same
        stamp): until a new path's schedule arrives, the previous complete plan stays active.
        """
        if mode == 'pid':
            return self.plan, None
        if self.schedule is not None and abs(self.schedule[0] - self.plan[0]) < 1e-6:
            self.complete = (self.plan, self.schedule)
        return self.complete
