"""
``planner_node``'s requests: a GetPlan request's or a Surface goal's target, checked, as a solve.

The checks answer at once what the worker would reject later (a start above the surface, a
non-finite target, a pitch bound out of range), with the reason as the message of
:class:`PlanRequestError`.
"""

from __future__ import annotations

import math
import os
from typing import Optional

import numpy as np

from .convert import pitch_of, pose_is_finite
from ..guidance.monitor import MAX_MISSION_PITCH_DEG
from ..guidance.planning import PLANNER_SEARCH, SurfacingRequest
from ..vehicle.surfacing import max_pitch_for, surfacing_problem


__all__ = ['PlanRequestError', 'surfacing_request', 'target_of', 'checked_request']


class PlanRequestError(ValueError):
    """A request that cannot be planned; the message is the reason."""


def surfacing_request(
    values: dict, model, constants, x0, pitch_deg, depth, tolerance, max_pitch_deg=None
) -> SurfacingRequest:
    """
    Return the worker's request: the planner parameters ``values``, ``model`` and ``constants``.

    From start ``x0`` to ``depth`` (m) at ``pitch_deg``; ``tolerance`` None: the model's;
    ``max_pitch_deg`` None: the parameter's pitch bound (max_pitch_for's convention otherwise).
    """
    p = values
    options = {
        **PLANNER_SEARCH,  # what no parameter sets (shooting_polish, parallel_starts)
        'n_particles': p['n_particles'],
        'c1': p['c1'],
        'c2': p['c2'],
        'max_iterations': p['max_iterations'],
        'stall_tol': p['stall_tol'],
        'stall_iterations': p['stall_iterations'],
        'initial_switches': p['initial_switches'],
        'max_switches': p['max_switches'],
        'n_screen': p['n_screen'],
        'n_cuts': p['n_cuts'],
        'time_budget': p['time_budget'],
        'first_signs': tuple(int(v) for v in p['first_signs']),
        'threads': min(p['solver_threads'], os.cpu_count() or 1),
    }
    bound = p['max_pitch_deg'] if max_pitch_deg is None else max_pitch_deg
    return SurfacingRequest(
        model=model.name,
        constants=constants,
        fin_limit=model.fin_limit - math.radians(p['plan_fin_margin_deg']),
        start=tuple(float(v) for v in x0),
        pitch_deg=float(pitch_deg),
        target_depth=float(depth),
        arc_lower=max(p['arc_lower'], 1e-9),
        arc_upper=p['arc_upper'] or None,
        tolerance=tolerance,
        options=options,
        seed=p['seed'],
        spacing=p['path_spacing'],
        max_pitch_deg=max_pitch_for(model.name, bound),
    )


def target_of(goal, values: dict) -> tuple:
    """
    Return the (depth m, pitch deg) a goal pose asks for; empty frame: the configured nest.

    ``goal``: a ``geometry_msgs/PoseStamped`` (GetPlan's goal, the Surface action's target).
    """
    if not goal.header.frame_id:
        return values['target_depth'], values['target_pitch_deg']
    if goal.header.frame_id != values['world_frame']:
        raise PlanRequestError(
            f'goal frame {goal.header.frame_id!r} is not {values["world_frame"]!r}'
        )
    if not pose_is_finite(goal.pose):
        raise PlanRequestError('goal pose has non-finite numbers')
    return goal.pose.position.z, math.degrees(pitch_of(goal.pose.orientation))


def checked_request(
    values: dict,
    model,
    constants,
    x0,
    goal,
    tolerance: float = 0.0,
    max_pitch_deg: Optional[float] = None,
) -> SurfacingRequest:
    """
    Return the request from start ``x0`` to ``goal`` (a pose, :func:`target_of`), checked.

    ``tolerance`` (m, rad; 0: the model's); PlanRequestError with the reason.
    """
    depth, pitch_deg = target_of(goal, values)
    tol = float(tolerance)
    if not math.isfinite(tol) or tol < 0:
        raise PlanRequestError(f'tolerance must be finite and >= 0, got {tol}')
    if x0[5] <= 0:
        raise PlanRequestError(f'the start is at or above the surface (depth {x0[5]:.3f} m)')
    if abs(x0[3]) >= math.radians(MAX_MISSION_PITCH_DEG):
        raise PlanRequestError(
            f'start pitch {math.degrees(x0[3]):.1f} deg is outside +-{MAX_MISSION_PITCH_DEG:g} deg'
        )
    if max_pitch_deg is not None and not math.isfinite(max_pitch_deg):
        raise PlanRequestError(f'the pitch bound must be finite, got {max_pitch_deg}')
    try:
        request = surfacing_request(
            values, model, constants, x0, pitch_deg, depth, tol or None, max_pitch_deg
        )
        # the same checks the worker makes, answered at once
        surfacing_problem(
            model,
            start=np.asarray(x0, dtype=float),
            pitch_deg=pitch_deg,
            target_depth=depth,
            arc_lower=request.arc_lower,
            arc_upper=request.arc_upper,
            tolerance=request.tolerance,
            max_pitch_deg=request.max_pitch_deg,
        )
    except ValueError as exc:
        raise PlanRequestError(str(exc).replace('surfacing: ', '')) from None
    return request
