"""
The stern plane as a servo: saturation, a first-order lag and a rate limit (numpy only).

A real fin does not jump to its command: a servo follows it with a time constant and at most
its rate.  :class:`FinActuator` moves the fin toward the (saturated) command as
``fin' = (command - fin) / time_constant``, clipped to +-``rate_limit``, solved exactly over
each step (a linear run at the rate limit, then the exponential approach), and returns the
fin's mean over the step, which is what a fixed-step integration of the vehicle holds.
``time_constant`` 0 and ``rate_limit`` 0 is the ideal fin of the paper: the command itself.

Defaults per model (:data:`FIN_ACTUATORS`): ``paper`` ideal, so its results stay the paper's;
``remus100`` a 0.1 s lag, the stern plane's time constant of Fossen's REMUS 100 (Fossen 2021,
*Handbook of Marine Craft Hydrodynamics and Motion Control*, 2nd ed.; ``T_delta = 0.1`` in the
MSS toolbox's and the Python Vehicle Simulator's ``remus100``), and no rate limit: no published
rate for its servo was found, and the lag alone limits a full 14-deg reversal to 140 deg/s at
its start.  Units: s, rad, rad/s.
"""

from __future__ import annotations

from dataclasses import dataclass
import math


__all__ = ['FinActuator', 'FIN_ACTUATORS', 'fin_actuator', 'servo_step']


@dataclass(frozen=True)
class FinActuator:
    """A first-order lag of ``time_constant`` s, a rate limit of ``rate_limit`` rad/s (0: none)."""

    time_constant: float = 0.0
    rate_limit: float = 0.0

    def __post_init__(self):
        for name in ('time_constant', 'rate_limit'):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(
                    f'fin actuator {name} must be a finite number >= 0, got {value!r}'
                )

    @property
    def ideal(self) -> bool:
        """Whether the fin is its command (no lag, no rate limit)."""
        return self.time_constant == 0 and self.rate_limit == 0

    def step(self, fin: float, command: float, dt: float) -> tuple:
        """
        Move ``fin`` toward ``command`` for ``dt`` s; return (fin, its mean over dt, its rate).

        The rate returned is the fin's rate at the end of the step (rad/s).
        """
        return servo_step(fin, command, dt, self.time_constant, self.rate_limit)


def servo_step(fin: float, command: float, dt: float, tau: float, rate: float) -> tuple:
    """
    One step of the servo of :class:`FinActuator` (plain arithmetic: numba compiles it too).

    Returns (fin after ``dt`` s, its mean over the step, its rate at the end); ``tau`` (s) and
    ``rate`` (rad/s) 0 mean no lag and no rate limit.
    """
    if (tau == 0.0 and rate == 0.0) or dt <= 0.0:
        return command, command, 0.0
    gap = command - fin
    sign = 1.0 if gap >= 0.0 else -1.0
    if tau == 0.0:  # a pure rate limiter
        run = min(abs(gap), rate * dt)
        t_run = run / rate
        new = fin + sign * run
        mean = ((fin + new) / 2.0 * t_run + new * (dt - t_run)) / dt
        return new, mean, (sign * rate if t_run >= dt else 0.0)
    # at the rate limit while the lag asks for more: |gap| > rate * tau
    linear = 0.0 if rate == 0.0 or abs(gap) <= rate * tau else (abs(gap) - rate * tau) / rate
    if linear >= dt:
        new = fin + sign * rate * dt
        return new, fin + sign * rate * dt / 2.0, sign * rate
    start = fin + sign * rate * linear  # where the exponential approach begins
    rest = dt - linear
    decay = math.exp(-rest / tau)
    new = command + (start - command) * decay
    exp_mean = command + (start - command) * tau / rest * (1.0 - decay)
    mean = ((fin + start) / 2.0 * linear + exp_mean * rest) / dt
    return new, mean, (command - new) / tau


#: The fin actuator each model flies with by default (see the module docstring).
FIN_ACTUATORS = {
    'paper': FinActuator(),
    'paper_literal': FinActuator(),
    'remus100': FinActuator(time_constant=0.1),
    'fossen_remus100': FinActuator(time_constant=0.1),  # Fossen's T_delta
}


def fin_actuator(model_name: str, time_constant=None, rate_limit=None) -> FinActuator:
    """
    Return ``model_name``'s default actuator with the values given (None or < 0: the model's).

    ``rate_limit`` in rad/s.
    """
    base = FIN_ACTUATORS.get(model_name, FinActuator())
    tau = base.time_constant if time_constant is None or time_constant < 0 else time_constant
    rate = base.rate_limit if rate_limit is None or rate_limit < 0 else rate_limit
    return FinActuator(float(tau), float(rate))
