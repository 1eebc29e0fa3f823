"""
Replans planned from the state the vehicle will be in when their answer arrives (no rclpy).

A replan's answer reaches the vehicle one solve's latency after the odometry it starts from.
Meanwhile the vehicle flies the plan in force.  A plan made from the measured state whose switch
falls inside that latency is switched late, when it is adopted; over topics at twice real time a
paper replan of 0.16 s is 0.32 s of the mission.  With a lookahead of ``L`` s the replan starts
from the state the plan in force reaches ``L`` s on, predicted on the request's model, and its
answer is that stretch of the plan in force followed by the new plan, from the measured stamp.
As long as the answer arrives within ``L`` s, the vehicle flies what was planned
(:func:`ahead_request`, :func:`with_prefix`).  Units: SI, radians.
"""

from __future__ import annotations

from dataclasses import replace
from types import SimpleNamespace
from typing import Optional

import numpy as np

from .planning import plan_data, ReplanRequest, request_model
from .replanning import shift_schedule
from ..solver.integrate import DivergenceError


__all__ = ['lookahead_prefix', 'ahead_request', 'with_prefix']


def lookahead_prefix(arcs, controls, elapsed: float, lookahead: float) -> tuple:
    """
    Return (arcs s, controls rad) of the plan in force from ``elapsed`` to ``elapsed + lookahead``.

    Empty when the plan ends before that (nothing is left to plan after the stretch).
    """
    remaining, levels = shift_schedule(arcs, controls, elapsed)
    ends = np.cumsum(remaining)
    if not (lookahead > 0 and ends.size and ends[-1] > lookahead):
        return np.empty(0), np.empty(0)
    keep = int(np.searchsorted(ends, lookahead)) + 1
    stretch = remaining[:keep].copy()
    stretch[-1] -= ends[keep - 1] - lookahead
    return stretch, levels[:keep]


def ahead_request(request: ReplanRequest) -> tuple:
    """
    Return ``(request, prefix)``: the replan from ``request.lookahead`` s on, and the stretch.

    ``prefix`` is (arcs s, controls rad) of the plan in force flown meanwhile, or None where there
    is nothing to look ahead to: no lookahead, a plan in force that ends within it, or a
    prediction that diverges.  The request returned starts from the predicted state, with the
    plan in force that much further flown.
    """
    if not request.lookahead > 0:
        return request, None
    arcs, controls = lookahead_prefix(
        request.arcs, request.controls, request.elapsed, request.lookahead
    )
    if not arcs.size:
        return request, None
    from ..vehicle.surfacing import simulate_schedule

    base = request.base
    try:
        flown = simulate_schedule(request_model(base), arcs, controls, start=base.start)
    except DivergenceError:
        return request, None
    predicted = np.asarray(flown.final_state, dtype=float)
    if not (np.all(np.isfinite(predicted)) and predicted[5] > base.target_depth):
        return request, None  # surfaced within the stretch: nothing left to plan
    ahead = replace(
        request,
        base=replace(base, start=tuple(float(v) for v in predicted)),
        elapsed=float(request.elapsed + np.sum(arcs)),
        lookahead=0.0,
    )
    return ahead, (arcs, controls)


def with_prefix(plan: dict, prefix: Optional[tuple], request: ReplanRequest) -> dict:
    """
    Return ``plan`` (a replan's plain data from the predicted state) from the measured state.

    The stretch ``prefix`` of :func:`ahead_request` is put in front of the plan's arcs (merged
    with its first arc where their controls agree), and the schedule, its fins and its samples
    are integrated again from ``request.base.start`` on the request's model.  ``lookahead`` (s)
    says how long the stretch is.  A failed plan, or no prefix, is returned as it is.
    """
    if prefix is None or not plan.get('success'):
        return plan
    from ..vehicle.surfacing import simulate_schedule

    arcs, controls = (list(np.asarray(v, dtype=float)) for v in prefix)
    new_arcs, new_controls = (list(np.asarray(plan[k], dtype=float)) for k in ('arcs', 'controls'))
    if new_controls and controls[-1] == new_controls[0]:
        arcs[-1] += new_arcs.pop(0)
        new_controls.pop(0)
    arcs, controls = np.array(arcs + new_arcs), np.array(controls + new_controls)
    base = request.base
    model = request_model(base)
    try:
        trajectory = simulate_schedule(model, arcs, controls, start=base.start)
    except DivergenceError as exc:
        return {**plan, 'success': False, 'message': f'the stretch looked ahead diverges: {exc}'}
    result = SimpleNamespace(
        t_f=float(np.sum(arcs)),
        arcs=arcs,
        controls=controls,
        switch_times=trajectory.switch_times,
        terminal_error=plan['terminal_error'],
        trajectory=trajectory,
    )
    looked = float(np.sum(prefix[0]))
    return {**plan, **plan_data(result, base.spacing, model), 'lookahead': looked}
