"""
The Kalman filter replans start from: the state, and what the model misses, estimated online.

:class:`StateFilter` is an extended Kalman filter of [u, w, q, theta, x, z] on the model the
replans plan on; in its offset-free form (:meth:`StateFilter.offset_free`, the ``closed_loop``
guidance's) it also estimates disturbance accelerations, the water current and the model's
uncertain constants.  :func:`constant_sensitivities` are the accelerations' sensitivities to
those constants (also what :func:`~auv_bangbang.guidance.planning.attribute_disturbance`
solves with).  Units: SI, radians.
"""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from .pairing import FinPairing
from .presets import (
    constants_prior_for,
    constants_walk_for,
    MAX_CONSTANT_CHANGE,
    process_noise_for,
)
from ..solver.integrate import rk4_steps


__all__ = [
    'StateFilter',
    'SENSITIVITY_STEP',
    'MAX_CONSTANT_CHANGE',
    'perturbed_models',
    'constant_sensitivities',
]

#: Relative change of one constant for its sensitivity (:func:`constant_sensitivities`).
SENSITIVITY_STEP = 1e-3


def perturbed_models(model, names) -> list:
    """Return ``model`` with each constant of ``names`` in turn ``SENSITIVITY_STEP`` larger."""
    return [model.with_constants([f'{name}*{1.0 + SENSITIVITY_STEP!r}']) for name in names]


def constant_sensitivities(model, perturbed, state, fin: float) -> np.ndarray:
    """
    Return the sensitivities of [u', w', q'] to relative changes of the constants, (3, n).

    ``perturbed``: :func:`perturbed_models` of ``model``; at ``state`` [u, w, q, theta, x, z]
    and ``fin`` (rad), per unit relative change (SI).
    """
    x = np.asarray(state, dtype=float)[None, :6]
    base = model.dynamics(x, float(fin))[0][:3]
    return np.column_stack(
        [(m.dynamics(x, float(fin))[0][:3] - base) / SENSITIVITY_STEP for m in perturbed]
    )


class StateFilter(FinPairing):
    """
    Filter the odometry with the model: an extended Kalman filter of [u, w, q, theta, x, z].

    Between two samples the estimate is integrated by RK4 on ``model`` with the fin held over
    the interval (its Jacobian by finite differences of that step), then corrected by the
    measurement.  ``noise``: the odometry's standard deviations in state order (u, w m/s, q
    rad/s, theta rad, x, z m); ``process_noise``: how far the model's accelerations may be off
    (u', w' m/s^2, q' rad/s^2, as white noise over each second), which weighs the model against
    the odometry: the vehicle is never exactly its model; ``kinematic_noise`` the same for
    theta' (rad/s), x' and z' (m/s), where an unknown water current goes (a filter whose depth
    trusts a model without the current lags behind the measured depth by decimetres).  A
    replan that starts from
    :meth:`state_at` rather than one noisy sample aims from where the vehicle is, as far as the
    model is right (over the last seconds of a REMUS surfacing, one standard deviation of w
    noise, 0.02 m/s, moves the predicted arrival pitch by 2.4 deg); on a model that is off, the
    estimate carries the model's error, which can weigh more than the noise it removes.

    With ``disturbance_noise`` (u', w' m/s^2, q' rad/s^2 per square-root second) the filter
    also estimates constant disturbance accelerations, a random walk of that spread, added to
    the model's (:attr:`disturbance`; the offset-free form of model-predictive control: the
    replans plan on ``model.with_disturbance(*disturbance)`` from :meth:`state_at`).  It starts
    at zero with ``disturbance_spread`` (the same units) and is clipped to +-``limit``.

    With ``current_noise`` (m/s per square-root second) it also estimates the water current
    [north, down] (m/s) as a random walk of that spread added to x' and z' (:attr:`current`;
    replans then plan in that current: the kinematics are exact, so a depth that runs ahead of
    u, w and theta is the current).  It starts at zero with ``current_spread`` (m/s) and is
    clipped to +-``current_limit``; ``kinematic_noise`` then stands for the kinematics' own
    error only (default 0.005 m/s on x' and z').

    With ``constants`` (names of ``model``'s uncertain constants) the filter also estimates
    each one's relative change (0.03 is 3 % larger) as a state, a random walk of
    ``constants_walk`` (per square-root second) from zero with ``constants_spread`` (the
    prior's standard deviation), clipped to +-``constants_limit`` where it is reported
    (:meth:`estimated_constants`; at most 1: a constant keeps its sign).  Their effect on [u',
    w', q'] is the model's sensitivity to them (1e-3 relative changes) at the estimate's state
    and the fin, held over each interval.
    Where the disturbance is one unknown acceleration, the constants' share of it follows the
    state and the fin: after the fin changes sign, the change of the model's error tells the
    fin's coefficients from the rest, and a replan on the estimated constants predicts the next
    arc, where a constant disturbance would keep the last arc's sign.

    A gap longer than ``window`` s or a state the model cannot integrate starts again from the
    measurement.
    """

    def __init__(
        self,
        model,
        noise=(0.02, 0.02, math.radians(0.1), math.radians(0.2), 0.5, 0.05),
        process_noise=(0.01, 0.01, math.radians(0.5)),
        kinematic_noise=None,
        window: float = 1.0,
        step: float = 0.01,
        disturbance_noise=None,
        disturbance_spread=(0.05, 0.05, 0.05),
        limit=(0.5, 0.5, 0.5),
        current_noise=None,
        current_spread=0.05,
        current_limit=2.0,
        constants=(),
        constants_spread=0.06,
        constants_walk=1e-3,
        constants_limit=MAX_CONSTANT_CHANGE,
    ):
        super().__init__(window)
        noise = np.asarray(noise, dtype=float)
        process = np.asarray(process_noise, dtype=float)
        if noise.shape != (6,) or not np.all(np.isfinite(noise) & (noise >= 0)):
            raise ValueError('noise must be six standard deviations >= 0 (state order)')
        if kinematic_noise is None:
            kinematic_noise = (1e-4, 0.05, 0.05) if current_noise is None else (1e-4, 5e-3, 5e-3)
        kinematic = np.asarray(kinematic_noise, dtype=float)
        if process.shape != (3,) or not np.all(np.isfinite(process) & (process > 0)):
            raise ValueError("process_noise must be three numbers > 0 (u', w', q')")
        if kinematic.shape != (3,) or not np.all(np.isfinite(kinematic) & (kinematic > 0)):
            raise ValueError("kinematic_noise must be three numbers > 0 (theta', x', z')")
        if not (math.isfinite(step) and step > 0):
            raise ValueError(f'the step must be > 0 s, got {step}')
        density = [process**2, kinematic**2]
        self.n_disturbance = 0
        if disturbance_noise is not None:
            walk = np.asarray(disturbance_noise, dtype=float)
            spread = np.asarray(disturbance_spread, dtype=float)
            if walk.shape != (3,) or not np.all(np.isfinite(walk) & (walk > 0)):
                raise ValueError("disturbance_noise must be three numbers > 0 (u', w', q')")
            if spread.shape != (3,) or not np.all(np.isfinite(spread) & (spread > 0)):
                raise ValueError("disturbance_spread must be three numbers > 0 (u', w', q')")
            density.append(walk**2)
            self.n_disturbance = 3
            self._initial_spread = spread**2
        self.n_current = 0
        if current_noise is not None:
            values = (current_noise, current_spread, current_limit)
            if not all(math.isfinite(v) and v > 0 for v in values):
                raise ValueError(
                    'current_noise, current_spread and current_limit must be numbers > 0 (m/s)'
                )
            density.append(np.full(2, float(current_noise) ** 2))
            self.n_current = 2
            self._current_spread = float(current_spread) ** 2
            self.current_limit = float(current_limit)
        self.constant_names = tuple(str(name) for name in constants)
        self.n_constants = len(self.constant_names)
        if self.n_constants:
            unknown = set(self.constant_names) - set(model.uncertain_constants())
            if unknown:
                raise ValueError(
                    f'constants must be uncertain constants of {model.name}, got '
                    f'{", ".join(sorted(unknown))}'
                )
            if not all(math.isfinite(v) and v > 0 for v in (constants_spread, constants_walk)):
                raise ValueError('constants_spread and constants_walk must be numbers > 0')
            if not (math.isfinite(constants_limit) and 0 < constants_limit <= 1):
                raise ValueError(f'constants_limit must be in (0, 1], got {constants_limit}')
            self.constants_limit = float(constants_limit)
            density.append(np.full(self.n_constants, float(constants_walk) ** 2))
            self._constants_spread = float(constants_spread) ** 2
            self._perturbed = perturbed_models(model, self.constant_names)
        self._sensitivity = np.zeros((3, self.n_constants))  # [u', w', q'] per relative change
        self.model = model
        self.limit = np.asarray(limit, dtype=float)
        # a noise-free channel still gets a floor: the gain stays finite
        self.measurement_covariance = np.diag(np.maximum(noise, 1e-6) ** 2)
        self.process_density = np.diag(np.concatenate(density))
        self.step = float(step)
        self.stamp = None  # s, of the estimate
        self.x = None  # [u, w, q, theta, x, z], then the disturbance and current, if estimated
        self.covariance = None
        self.fin = 0.0
        self._propagate(np.concatenate([self.model.start, np.zeros(self._extra)]), 0.0, 0.01)

    @property
    def _extra(self) -> int:
        return self.n_disturbance + self.n_current + self.n_constants

    @property
    def _walk(self) -> slice:  # the disturbance's entries of the state
        return slice(6, 6 + self.n_disturbance)

    @property
    def _carried(self) -> slice:  # the current's
        return slice(6 + self.n_disturbance, 6 + self.n_disturbance + self.n_current)

    @property
    def _changes(self) -> slice:  # the constants' relative changes
        start = 6 + self.n_disturbance + self.n_current
        return slice(start, start + self.n_constants)

    @classmethod
    def offset_free(
        cls,
        model,
        noise,
        disturbance_walk: float,
        current_walk: float = 0.0,
        estimate_constants: bool = False,
        constants_prior: Optional[tuple] = None,
    ):
        """
        Return the filter of offset-free replanning (guidance ``replan_kalman``).

        It estimates constant disturbance accelerations (a random walk of ``disturbance_walk``
        on u', w' and q'), with ``current_walk`` > 0 (m/s per square-root second) the water
        current, and with ``estimate_constants`` every uncertain constant of ``model`` with the
        prior ``constants_prior`` (``constants_spread``, ``constants_limit``; default the model's,
        :func:`~auv_bangbang.guidance.presets.constants_prior_for`); replans plan on what
        :meth:`offsets` and :meth:`estimated_constants` return.  The process noise and the
        constants' walk are the model's
        (:func:`~auv_bangbang.guidance.presets.process_noise_for`,
        :func:`~auv_bangbang.guidance.presets.constants_walk_for`).
        """
        spread, limit = constants_prior or constants_prior_for(model.name)
        return cls(
            model,
            noise=noise,
            process_noise=process_noise_for(model.name),
            constants_walk=constants_walk_for(model.name),
            disturbance_noise=(disturbance_walk,) * 3,
            current_noise=current_walk or None,
            constants=model.uncertain_constants() if estimate_constants else (),
            constants_spread=spread,
            constants_limit=limit,
        )

    def offsets(self) -> tuple:
        """Return (:attr:`disturbance`, :attr:`current`): what a replan plans with."""
        return self.disturbance, self.current

    def estimated_constants(self) -> tuple:
        """Return the estimated constants as ``name*factor`` entries (none estimated: ())."""
        if self.x is None or not self.n_constants:
            return ()
        changes = np.clip(self.x[self._changes], -self.constants_limit, self.constants_limit)
        return tuple(f'{name}*{1.0 + float(c)!r}' for name, c in zip(self.constant_names, changes))

    def constants_covariance(self) -> Optional[np.ndarray]:
        """Return the covariance of the constants' relative changes (n, n), or None."""
        if self.covariance is None or not self.n_constants:
            return None
        return self.covariance[self._changes, self._changes].copy()

    def reset(self) -> None:
        """Forget the estimate and every pending sample."""
        super().reset()
        self.stamp = self.x = self.covariance = None

    def set_model(self, model) -> None:
        """Predict with ``model`` from now on (e.g. the planner's model with its estimate)."""
        self.model = model
        if self.n_constants:
            self._perturbed = perturbed_models(model, self.constant_names)

    @property
    def disturbance(self) -> Optional[np.ndarray]:
        """Return the estimated disturbance [u', w', q'] (SI), or None (none estimated yet)."""
        if self.x is None or not self.n_disturbance:
            return None
        return np.clip(self.x[self._walk], -self.limit, self.limit)

    @property
    def current(self) -> Optional[tuple]:
        """Return the estimated water current [north, down] in m/s, or None (none estimated)."""
        if self.x is None or not self.n_current:
            return None
        c = np.clip(self.x[self._carried], -self.current_limit, self.current_limit)
        return (float(c[0]), float(c[1]))

    def _latest_stamp(self) -> Optional[float]:
        return self.stamp

    def _propagate(self, x, fin: float, dt: float) -> np.ndarray:
        n = max(1, int(math.ceil(dt / self.step - 1e-9)))
        out = x.copy()
        out[:6] = rk4_steps(self.model.dynamics, x[:6], fin, dt / n, n)[-1]
        if self.n_disturbance:  # the disturbance acts on the velocities over the interval
            out[:3] += x[self._walk] * dt
        if self.n_current:  # the current carries the vehicle
            out[4:6] += x[self._carried] * dt
        if self.n_constants:  # so do the constants' changes, at the interval's sensitivity
            out[:3] += self._sensitivity @ x[self._changes] * dt
        return out

    def _sensitivities(self, state, fin: float) -> None:
        """Hold the constants' sensitivities at ``state`` and ``fin`` for the next interval."""
        if not self.n_constants:
            return
        columns = constant_sensitivities(self.model, self._perturbed, state, fin)
        if np.all(np.isfinite(columns)):
            self._sensitivity = columns

    def _restart(self, stamp: float, state) -> None:
        self.stamp = float(stamp)
        self.x = np.concatenate([np.array(state, dtype=float), np.zeros(self._extra)])
        covariance = np.zeros((self.x.size, self.x.size))
        covariance[:6, :6] = self.measurement_covariance
        if self.n_disturbance:
            covariance[self._walk, self._walk] = np.diag(self._initial_spread)
        if self.n_current:
            covariance[self._carried, self._carried] = np.eye(2) * self._current_spread
        if self.n_constants:
            covariance[self._changes, self._changes] = (
                np.eye(self.n_constants) * self._constants_spread
            )
        self.covariance = covariance

    def add(self, stamp: float, state, fin: float) -> None:
        """Correct the estimate with ``state`` measured at ``stamp`` (s), ``fin`` held up to it."""
        state = np.asarray(state, dtype=float)
        if state.shape != (6,) or not (np.all(np.isfinite(state)) and math.isfinite(fin)):
            return  # a bad measurement is not evidence
        self.fin = float(fin)
        if self.x is None or stamp < self.stamp or stamp - self.stamp > self.window:
            self._restart(stamp, state)
            return
        dt = stamp - self.stamp
        if dt <= 0.0:
            return
        n = self.x.size
        self._sensitivities(self.x, fin)
        predicted = self._propagate(self.x, fin, dt)
        delta = 1e-6
        jacobian = np.eye(n)  # the offsets: held, and added to the rates over the interval
        for j in range(6):  # the vehicle's state: finite differences of the step
            shifted = self.x.copy()
            shifted[j] += delta
            jacobian[:, j] = (self._propagate(shifted, fin, dt) - predicted) / delta
        if self.n_disturbance:
            jacobian[:3, self._walk] = np.eye(3) * dt
        if self.n_current:
            jacobian[4:6, self._carried] = np.eye(2) * dt
        if self.n_constants:
            jacobian[:3, self._changes] = self._sensitivity * dt
        if not (np.all(np.isfinite(predicted)) and np.all(np.isfinite(jacobian))):
            self._restart(stamp, state)
            return
        p = jacobian @ self.covariance @ jacobian.T + self.process_density * dt
        r = self.measurement_covariance
        gain = np.linalg.solve((p[:6, :6] + r).T, p[:, :6].T).T  # P H' (H P H' + R)^-1, H = [I 0]
        keep = np.eye(n)
        keep[:, :6] -= gain
        self.x = predicted + gain @ (state - predicted[:6])
        self.covariance = keep @ p @ keep.T + gain @ r @ gain.T  # Joseph form
        self.stamp = float(stamp)

    def state_at(self, stamp: float) -> Optional[np.ndarray]:
        """Return the state estimate at ``stamp`` (s; predicted on with the last fin), or None."""
        if self.x is None:
            return None
        x = self.x
        dt = float(stamp) - self.stamp
        if dt > 0.0:
            x = self._propagate(self.x, self.fin, dt)
            if not np.all(np.isfinite(x)):
                return None
        return x[:6].copy()
