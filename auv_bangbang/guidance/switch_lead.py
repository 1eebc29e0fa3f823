"""
The first switch planned early by what the odometry cannot rule out (no rclpy).

A paper vehicle whose fin switches nose-down 0.5 s after its optimum's switch cannot pitch down
to 10 deg before it surfaces; one that switches 1 s early loses 0.4-1.8 % of its time.  A
replan whose plan holds the fin nose-up and then switches is therefore planned again on the
model whose switch comes ``switch_lead`` standard deviations earlier, the standard deviation
that the Kalman filter's covariance of the constants leaves the switch time
(:func:`switch_lead_request`).  Units: SI, radians.
"""

from __future__ import annotations

from dataclasses import replace
import math
from typing import Optional

import numpy as np

from .kalman import perturbed_models, SENSITIVITY_STEP
from .planning import ReplanRequest, request_model
from ..solver.integrate import DivergenceError, rk4_steps


__all__ = [
    'first_switch_gradient',
    'first_switch_spread',
    'switch_lead_request',
    'ARC_STEP',
    'GRADIENT_STEP',
]


def first_switch_gradient(model, start, arcs, controls, perturbed) -> Optional[np.ndarray]:
    """
    Return the first switch time's sensitivities to relative changes of constants (s), or None.

    ``arcs`` (s) and ``controls`` (rad) reach the surface at the target pitch from ``start`` on
    ``model``; ``perturbed``: the model with each constant in turn
    :data:`~auv_bangbang.guidance.kalman.SENSITIVITY_STEP` larger.  The first and the last arc
    move so that the terminal depth and pitch stay where they are (the implicit function of
    the two terminal conditions), integrated by compiled RK4 at :data:`GRADIENT_STEP`.
    """

    def terminal(m, a):
        x = np.asarray(start, dtype=float)[:6]
        for duration, fin in zip(a, controls):
            n = max(1, int(math.ceil(duration / GRADIENT_STEP - 1e-9)))
            x = rk4_steps(m.dynamics, x, float(fin), duration / n, n)[-1]
        if not np.all(np.isfinite(x)):
            raise DivergenceError('the schedule diverged')
        return np.array([x[5], x[3]])

    arcs = np.asarray(arcs, dtype=float)
    try:
        reached = terminal(model, arcs)
        moved = np.zeros((2, 2))
        for column, k in enumerate((0, arcs.size - 1)):
            longer = arcs.copy()
            longer[k] += ARC_STEP
            moved[:, column] = (terminal(model, longer) - reached) / ARC_STEP
        changed = np.column_stack(
            [(terminal(m, arcs) - reached) / SENSITIVITY_STEP for m in perturbed]
        )
        gradient = -np.linalg.solve(moved, changed)[0]
    except (DivergenceError, np.linalg.LinAlgError, ValueError):
        return None
    return gradient if np.all(np.isfinite(gradient)) else None


#: Arc change (s) of :func:`first_switch_gradient`'s finite differences, and its RK4 step (s).
ARC_STEP = 1e-4
GRADIENT_STEP = 0.01


def first_switch_spread(request: ReplanRequest, plan: dict) -> Optional[tuple]:
    """
    Return ``(gradient, P gradient, sigma)`` of ``plan``'s first switch time, or None.

    ``gradient`` (s per relative change) is :func:`first_switch_gradient` on the request's
    model, from its start, for the constants of ``request.lead_constants`` (names, covariance
    ``P`` rows); ``sigma`` (s) the switch time's standard deviation, ``sqrt(g' P g)``.  None
    without constants, or where the gradient or a positive variance is not found.
    """
    if not request.lead_constants:
        return None
    names, rows = request.lead_constants
    model = request_model(request.base)
    gradient = first_switch_gradient(
        model,
        np.asarray(request.base.start, dtype=float),
        plan['arcs'],
        np.asarray(plan['controls'], dtype=float),
        perturbed_models(model, names),
    )
    if gradient is None:
        return None
    spread = np.asarray(rows, dtype=float) @ gradient
    variance = float(gradient @ spread)
    if not (math.isfinite(variance) and variance > 0):
        return None
    return gradient, spread, math.sqrt(variance)


def switch_lead_request(request: ReplanRequest, plan: dict) -> Optional[ReplanRequest]:
    """
    Return ``request`` on the model whose first switch comes earlier, or None (nothing to lead).

    For a ``plan`` that holds the fin nose-up (negative) and then switches nose-down: the
    switch time's standard deviation ``sigma`` follows from its sensitivities to the
    estimated constants (:func:`first_switch_gradient`) and their covariance
    (``request.lead_constants``); the constants move by ``-lead P g / sigma^2`` (``lead`` =
    ``switch_lead`` sigma), the most likely change that moves the switch ``lead`` s earlier to
    first order.  The returned request is warm-started from ``plan``, without a pitch
    relaxation: where that model reaches no schedule to the target, ``plan`` stays.  A vehicle
    that arrives steep when its fin switches a fraction of a second late, and loses little when
    it switches early, is planned to switch early by what the odometry cannot rule out.
    """
    controls = np.asarray(plan['controls'], dtype=float)
    if not (controls.size >= 2 and controls[0] < 0 < controls[1]):
        return None
    found = first_switch_spread(request, plan)
    if found is None:
        return None
    _, spread, sigma = found
    names = request.lead_constants[0]
    change = -request.switch_lead * spread / sigma
    entries = tuple(f'{name}*{1.0 + float(c)!r}' for name, c in zip(names, change))
    return replace(
        request,
        base=replace(request.base, constants=tuple(request.base.constants) + entries),
        arcs=tuple(float(a) for a in plan['arcs']),
        controls=tuple(float(c) for c in controls),
        elapsed=0.0,
        pitch_relax_deg=0.0,  # a lead that no schedule of its model flies is no lead
        global_search=False,
        switch_lead=0.0,
    )
