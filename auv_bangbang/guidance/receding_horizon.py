"""
When to replan, and how (the rule ``planner_node`` and the offline loop share, without the solve).

:class:`RecedingHorizon` holds the plan in force and says when a replan is due;
:func:`fallback_options` sets up the search a replan falls back to
(:func:`.replanning.replan_surfacing`).  This module needs only numpy, so the planner node's
own process runs the rule without loading the optimizers (its solver process has them).
Units: SI, radians.
"""

from __future__ import annotations

from dataclasses import dataclass
import math

import numpy as np


__all__ = ['RecedingHorizon', 'fallback_options', 'flies_nose_down']


def fallback_options(options: dict, period: float) -> dict:
    """
    Return the global search options a replan falls back to.

    Its time budget is cut to the replan period (at least 1 s): a search that outlasts the
    period answers for a state long gone, while the plan in force flies on.
    """
    budget = options.get('time_budget')
    cut = max(1.0, float(period))
    return {**options, 'time_budget': cut if budget is None else min(float(budget), cut)}


def flies_nose_down(arcs, controls, elapsed: float) -> bool:
    """Return whether a plan (arcs s, controls rad) flies the fin nose-down at ``elapsed`` s."""
    flying = int(np.searchsorted(np.cumsum(arcs), elapsed))
    return flying < len(controls) and controls[flying] > 0


@dataclass
class RecedingHorizon:
    """
    When to replan, and the plan in force (the rule ``planner_node`` and the offline loop share).

    A replan is due every ``period`` s (of the mission clock) from the stamp of the last plan
    or replan attempt, while a plan is in force, the vehicle is below the surface and more than
    ``freeze`` s of the plan are left.  ``period`` 0 never replans.  The plan in force is
    ``(stamp s, arcs s, controls rad, t_f s)``.
    """

    period: float = 0.0
    freeze: float = 3.0

    def __post_init__(self):
        for name in ('period', 'freeze'):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise ValueError(f'replan {name} must be a finite number of seconds >= 0')
        self.plan = None
        self.last_attempt = None

    def adopt(self, stamp: float, arcs, controls, t_f: float) -> None:
        """Take the plan in force: its schedule starts at ``stamp`` (s) and lasts ``t_f`` s."""
        self.plan = (
            float(stamp),
            np.asarray(arcs, dtype=float),
            np.asarray(controls, dtype=float),
            float(t_f),
        )
        self.last_attempt = float(stamp)

    def drop(self) -> None:
        """Stop replanning (no plan in force)."""
        self.plan = self.last_attempt = None

    def elapsed(self, stamp: float) -> float:
        """Seconds of the plan in force flown at ``stamp``."""
        return float(stamp) - self.plan[0]

    def due(self, stamp: float, depth: float) -> bool:
        """Return whether a replan from a measurement at ``stamp`` (s), ``depth`` (m) is due."""
        if self.period <= 0 or self.plan is None or not depth > 0:
            return False
        return (
            stamp - self.last_attempt >= self.period - 1e-9
            and self.plan[3] - self.elapsed(stamp) > self.freeze
        )

    def attempted(self, stamp: float) -> None:
        """Record a replan attempt at ``stamp`` (a failed one keeps the plan in force)."""
        self.last_attempt = float(stamp)
