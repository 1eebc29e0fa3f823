"""
Warm-started replanning of a surfacing plan from the live state.

A plan in force is a bang-bang schedule (arc durations, fin per arc) that started ``elapsed``
seconds ago.  :func:`shift_schedule` drops the arcs already flown and shortens the current one;
:func:`replan_surfacing` re-solves that structure from the measured state by SLSQP with the exact
terminal constraint (one local solve, no swarm) and falls back to the planner's global IPSO-SQP
search when the local solve fails.  No ROS here: the planner node and the offline loop call the
same function.  Units: SI, radians.
"""

from __future__ import annotations

import time
from typing import Optional

import numpy as np
from scipy.optimize import OptimizeResult

from .auv_models import surfacing_problem
from .integrate import DivergenceError
from .solver import collapse_arcs, solve_bangbang, SolverOptions, verify_arcs
from .sqp import refine_arcs


__all__ = ['shift_schedule', 'replan_surfacing', 'ReplanResult']


class ReplanResult(OptimizeResult):
    """
    Answer of :func:`replan_surfacing`.

    Fields: ``success``, ``message``, ``method`` (``warm``: the local solve of the shifted
    schedule; ``global``: the fallback search; ``none``: both failed), ``arcs`` (s),
    ``controls`` (rad), ``switch_times`` (s from the new start), ``t_f`` (s from the new start),
    ``terminal_error``, ``nfev`` (trajectory integrations), ``wall_time`` (s), ``warm_message``.
    """


def shift_schedule(arcs, controls, elapsed: float, min_arc: float = 1e-6):
    """
    Return the schedule still to fly ``elapsed`` seconds after its start.

    Arcs already flown are dropped, the current one is shortened (to at least ``min_arc``).
    Returns (arcs, controls); empty when the whole schedule has been flown.
    """
    arcs = np.asarray(arcs, dtype=float)
    controls = np.asarray(controls, dtype=float)
    if arcs.shape != controls.shape:
        raise ValueError('a schedule needs one control per arc')
    if not np.isfinite(elapsed) or elapsed < 0:
        raise ValueError(f'elapsed time must be finite and >= 0, got {elapsed}')
    ends = np.cumsum(arcs)
    keep = ends > elapsed
    remaining = np.maximum(ends[keep] - np.maximum(ends[keep] - arcs[keep], elapsed), min_arc)
    return remaining, controls[keep]


def _warm_starts(remaining, levels, n_constraints: int, extra: float = 0.2):
    """
    Yield the schedules a warm start tries, in order.

    First the shifted schedule itself.  When it has fewer arcs than terminal constraints (the
    last arc alone cannot absorb a drift in both depth and pitch), then the schedule extended by
    a short opposite arc at its end, and at its start: the structure gains the switch it needs.
    """
    if remaining.size == 0:
        return
    yield remaining, levels
    if remaining.size < n_constraints:
        yield np.append(remaining, extra), np.append(levels, -levels[-1])
        yield np.insert(remaining, 0, extra), np.insert(levels, 0, -levels[0])


def replan_surfacing(
    model,
    start,
    arcs,
    controls,
    elapsed: float,
    *,
    pitch_deg: float = 10.0,
    target_depth: float = 0.0,
    tolerance: Optional[float] = None,
    fallback_options: Optional[dict] = None,
    seed: int = 0,
) -> ReplanResult:
    """
    Replan from ``start`` ([u, w, q, theta, x, z]) the schedule that began ``elapsed`` s ago.

    The shifted schedule is refined by SLSQP on ``model``'s surfacing problem (the terminal
    depth and pitch exact, depth >= 0 on the way) and verified by the accurate integrator.  If
    that fails, ``fallback_options`` (SolverOptions fields; None: no fallback) run the global
    IPSO-SQP search from the same start.
    """
    started = time.perf_counter()
    problem = surfacing_problem(
        model, start=start, pitch_deg=pitch_deg, target_depth=target_depth, tolerance=tolerance
    )
    nfev = 0
    warm_message = 'no schedule left to refine'
    remaining, levels = shift_schedule(arcs, controls, elapsed, problem.arc_bounds[0])
    for candidate, candidate_levels in _warm_starts(remaining, levels, len(problem.constrained)):
        refined = refine_arcs(problem, candidate_levels, candidate, mode='exact')
        nfev += refined.nfev
        ok = (
            np.isfinite(refined.t_f)
            and refined.terminal_error <= problem.terminal_tolerance
            and refined.violation <= 1e-10
        )
        if not ok:
            warm_message = (
                f'local solve missed the target (terminal error {refined.terminal_error:.3g})'
            )
            continue
        kept, kept_levels = collapse_arcs(refined.x, candidate_levels, 1e-5)
        try:
            trajectory, error, path_ok = verify_arcs(problem, kept, kept_levels)
        except DivergenceError as exc:
            warm_message = str(exc)
            continue
        if error <= problem.terminal_tolerance and path_ok:
            return ReplanResult(
                success=True,
                message='warm-started replan',
                method='warm',
                arcs=kept,
                controls=kept_levels,
                switch_times=trajectory.switch_times,
                t_f=float(np.sum(kept)),
                terminal_error=float(error),
                nfev=nfev,
                wall_time=time.perf_counter() - started,
                warm_message='',
                trajectory=trajectory,
            )
        warm_message = f'verification failed (terminal error {error:.3g}, path ok {path_ok})'
    if fallback_options is not None:
        result = solve_bangbang(problem, options=SolverOptions(**fallback_options), seed=seed)
        nfev += result.nfev
        if result.success:
            return ReplanResult(
                success=True,
                message='global search (the warm start failed)',
                method='global',
                arcs=result.arcs,
                controls=result.controls,
                switch_times=result.switch_times,
                t_f=result.t_f,
                terminal_error=result.terminal_error,
                nfev=nfev,
                wall_time=time.perf_counter() - started,
                warm_message=warm_message,
                trajectory=result.trajectory,
            )
        warm_message += f'; global search: {result.message}'
    return ReplanResult(
        success=False,
        message=f'no replan: {warm_message}',
        method='none',
        arcs=np.empty(0),
        controls=np.empty(0),
        switch_times=np.empty(0),
        t_f=float('inf'),
        terminal_error=float('inf'),
        nfev=nfev,
        wall_time=time.perf_counter() - started,
        warm_message=warm_message,
        trajectory=None,
    )
