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

from dataclasses import replace
import math
import time
from typing import Optional

import numpy as np
from scipy.optimize import OptimizeResult

from ..solver.integrate import DivergenceError, rk4_steps
from ..solver.search import solve_bangbang, SolverOptions
from ..solver.sqp import refine_arcs
from ..solver.structure import collapse_arcs, reaches_target, verify_arcs
from ..vehicle.dynamics import is_hold
from ..vehicle.surfacing import replan_arc_upper, surfacing_problem


__all__ = [
    'shift_schedule',
    'replan_surfacing',
    'ReplanResult',
]


#: a warm replan is checked by compiled RK4 at this fraction of the step it was refined with (the
#: global search's plans by the adaptive DOP853, which costs a REMUS replan 90 ms of its 170)
VERIFY_STEP_FRACTION = 0.5


class ReplanResult(OptimizeResult):
    """
    Answer of :func:`replan_surfacing`.

    Fields: ``success``, ``message``, ``method`` (``warm``: the local solve of the shifted
    schedule; ``global``: the fallback search; ``relaxed``: the shifted schedule to the nearest
    reachable pitch; ``none``: all failed), ``arcs`` (s), ``controls`` (rad), ``switch_times``
    (s from the new start), ``t_f`` (s from the new start), ``terminal_error``, ``pitch_deg``
    (the arrival pitch aimed at), ``nfev`` (trajectory integrations), ``wall_time`` (s),
    ``warm_message``.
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
    if remaining.size < n_constraints:  # (a hold arc has no opposite)
        if not is_hold(levels[-1]):
            yield np.append(remaining, extra), np.append(levels, -levels[-1])
        if not is_hold(levels[0]):
            yield np.insert(remaining, 0, extra), np.insert(levels, 0, -levels[0])


def _refine(problem, levels, arcs):
    """
    SLSQP at 8x the accurate step, then Newton to the terminal constraints at the accurate one.

    (SLSQP at the accurate step took 8 integrations of a REMUS replan's 60 s where the
    correction takes 2-3; it stays the fallback.  A warm start converges in 2-6 iterations;
    SLSQP can then circle a feasible point at its ftol for 100, 0.8 s on REMUS: the correction
    needs a feasible point, not the last digit of t_f, so 20 at most.  A schedule that cannot
    reach the target stops as a screening does: its error stalls, or its coarse pass ends far
    off and the accurate step is not tried.)
    """
    tolerance = 10.0 * problem.terminal_tolerance
    return refine_arcs(
        problem,
        levels,
        arcs,
        mode='exact',
        max_iterations=20,
        correct='always',
        stall_iterations=5,
        stall_above=tolerance,
        give_up_above=tolerance,
    )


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
    final_arc_margin: float = 0.0,
    max_pitch_deg: Optional[float] = None,
    pitch_relax_deg: float = 0.0,
    arc_upper: Optional[float] = None,
) -> ReplanResult:
    """
    Replan from ``start`` ([u, w, q, theta, x, z]) the schedule that began ``elapsed`` s ago.

    The shifted schedule is refined by SLSQP on ``model``'s surfacing problem (the terminal
    depth and pitch exact, depth >= 0 on the way) and checked by RK4 at half its step.  If
    that fails, ``fallback_options`` (SolverOptions fields; None: no fallback) run the global
    IPSO-SQP search from the same start.

    ``final_arc_margin`` (rad): the last arc is planned that much inside the fin limit, so the
    tracking controller keeps authority in the final approach, where the arrival pitch is most
    sensitive (a REMUS pitches down about 12 deg/s there: 0.1 s early is 1.2 deg too high). Where
    no schedule reaches the target with the margin, the shifted schedule is refined again with the
    whole fin on the last arc (the margin is authority in reserve) before the fallback.
    A replan left with the last arc alone (one duration for two terminal conditions) moves
    that arc's fin level, up to the fin limit, rather than add a short pulse of the other sign
    (:func:`final_arc_level`): a servo cannot fly a pulse of a few hundredths of a second, the
    fin would swing across its range twice for it, and a level below the limit keeps fin in
    reserve for the next replan where a pulse spends it at once.  Unless the level costs more
    than :data:`LEVEL_SLACK`: a long lone arc holds its whole fin and ends on a pulse (inside
    the margin) instead.
    ``max_pitch_deg``: the plan's pitch bound
    (:func:`~auv_bangbang.vehicle.surfacing.surfacing_problem`); ``arc_upper`` (s) the longest
    arc (None: :func:`~auv_bangbang.vehicle.surfacing.replan_arc_upper`).

    ``pitch_relax_deg`` (deg, 0: off): when no schedule reaches ``pitch_deg`` on the model, the
    shifted schedule is refined to arrive at the nearest pitch that it can reach, 1, 2, 4, 8 deg
    off (up to ``pitch_relax_deg``, above the target first), rather than keep a plan in force
    that is known to miss by more; the next replan aims at ``pitch_deg`` again.  Such a result
    has ``method`` ``relaxed`` and its ``pitch_deg``.
    """
    started = time.perf_counter()
    if not (math.isfinite(final_arc_margin) and 0 <= final_arc_margin < model.fin_limit):
        raise ValueError(f'final_arc_margin must be in [0, fin limit), got {final_arc_margin}')
    if not (math.isfinite(pitch_relax_deg) and 0 <= pitch_relax_deg <= 30):
        raise ValueError(f'pitch_relax_deg must be in [0, 30] deg, got {pitch_relax_deg}')

    if arc_upper is None:
        arc_upper = replan_arc_upper(model.name, float(start[5]))

    def problem_for(aim_deg):
        return surfacing_problem(
            model,
            arc_upper=arc_upper,
            start=start,
            pitch_deg=aim_deg,
            target_depth=target_depth,
            tolerance=tolerance,
            max_pitch_deg=max_pitch_deg,
        )

    problem = problem_for(pitch_deg)
    remaining, shifted = shift_schedule(arcs, controls, elapsed, problem.arc_bounds[0])
    levels = shifted
    if levels.size and final_arc_margin > 0 and not is_hold(levels[-1]):
        levels = levels.copy()
        levels[-1] = np.sign(levels[-1]) * min(abs(levels[-1]), model.fin_limit - final_arc_margin)
    found, warm_message, nfev = _warm_replan(problem, remaining, levels, True, shifted)
    if found is not None:
        return _replan_result(found, 'warm-started replan', 'warm', pitch_deg, nfev, started)
    if levels is not shifted:  # the margin is authority in reserve: use it rather than fail
        found, _, used = _warm_replan(problem, remaining, shifted, True)
        nfev += used
        if found is not None:
            message = f'warm-started replan with the whole fin on the last arc ({warm_message})'
            return _replan_result(found, message, 'warm', pitch_deg, nfev, started, warm_message)
    if fallback_options is not None:
        options = SolverOptions(**fallback_options)
        if options.time_budget is not None:  # the budget is the replan's: what the warm left
            spent = time.perf_counter() - started
            left = max(MIN_FALLBACK_SHARE * options.time_budget, options.time_budget - spent)
            options = replace(options, time_budget=left)
        result = solve_bangbang(problem, options=options, seed=seed)
        nfev += result.nfev
        if result.success:
            found = (result.arcs, result.controls, result.trajectory, result.terminal_error)
            return _replan_result(
                found,
                'global search (the warm start failed)',
                'global',
                pitch_deg,
                nfev,
                started,
                warm_message,
            )
        warm_message += f'; global search: {result.message}'
    relaxed = _nearest_reachable(
        problem_for, remaining, levels, pitch_deg, pitch_relax_deg, max_pitch_deg
    )
    if relaxed is not None:
        found, aim, used = relaxed
        message = (
            f'warm-started replan aiming at {aim:.3g} deg ({pitch_deg:g} deg is out of reach: '
            f'{warm_message})'
        )
        return _replan_result(found, message, 'relaxed', aim, nfev + used, started, warm_message)
    return ReplanResult(
        success=False,
        message=f'no replan: {warm_message}',
        method='none',
        arcs=np.empty(0),
        controls=np.empty(0),
        switch_times=np.empty(0),
        t_f=float('inf'),
        terminal_error=float('inf'),
        pitch_deg=float(pitch_deg),
        nfev=nfev,
        wall_time=time.perf_counter() - started,
        warm_message=warm_message,
        trajectory=None,
    )


#: The least share of its time budget a replan's fallback search keeps, however long the warm
#: start took.
MIN_FALLBACK_SHARE = 0.25

#: How far (deg) a replan whose target pitch is out of reach moves its aim, nearest first.
RELAX_STEPS_DEG = (1.0, 2.0, 4.0, 8.0)


def _nearest_reachable(problem_for, remaining, levels, pitch_deg, relax_deg, max_pitch_deg):
    """
    Return ``(found, aim deg, nfev)`` for the nearest arrival pitch the schedule reaches, or None.

    ``problem_for(aim deg)`` builds the surfacing problem aiming there.  Offsets of
    ``RELAX_STEPS_DEG`` (up to ``relax_deg``), above the target first; after the first offset
    that works, two bisections towards the last one that did not.
    """
    if not relax_deg > 0:
        return None
    limit = min(60.0, float(max_pitch_deg)) if max_pitch_deg else 60.0
    nfev = 0

    def attempt(aim):
        nonlocal nfev
        if not abs(aim) < limit:
            return None
        found, _, used = _warm_replan(problem_for(aim), remaining, levels)
        nfev += used
        return found

    missed = 0.0
    for offset in [d for d in RELAX_STEPS_DEG if d < relax_deg] + [float(relax_deg)]:
        for sign in (1.0, -1.0):
            found = attempt(pitch_deg + sign * offset)
            if found is None:
                continue
            for _ in range(2):
                middle = 0.5 * (missed + offset)
                closer = attempt(pitch_deg + sign * middle)
                if closer is None:
                    missed = middle
                else:
                    found, offset = closer, middle
            return found, pitch_deg + sign * offset, nfev
        missed = offset
    return None


#: Newton iterations of :func:`final_arc_level` (it converges in 2-4 from a replan's shift).
FINAL_LEVEL_ITERATIONS = 8


def final_arc_level(problem, duration: float, level: float):
    """
    Solve the duration (s) and fin level (rad) of a lone last arc for the terminal conditions.

    ``problem`` has two constrained terminal states (depth and pitch); the arc starts at its
    ``x0`` with ``duration`` and ``level`` (a fin angle).  Newton on the terminal error in both,
    by compiled RK4 at the problem's accurate step, the level kept on the same side of zero and
    within the fin limit (a margin's reserve is used when the vehicle needs it).  Returns
    ``(duration, level, nfev)``, or ``(None, None, nfev)`` when it does not converge within
    those bounds.
    """
    index = list(problem.constrained)
    target = np.asarray(problem.target, dtype=float)[index]
    top, sign = float(problem.u_max), math.copysign(1.0, level)
    step = problem.accurate_step
    nfev = 0

    def error(z):
        nonlocal nfev
        nfev += 1
        n = max(1, math.ceil(z[0] / step))
        end = rk4_steps(problem.dynamics, problem.x0, z[1], z[0] / n, n)[-1]
        return end[index] - target

    if len(index) != 2 or not (duration > 0 and 0 < abs(level) <= top):
        return None, None, nfev
    z = np.array([float(duration), float(level)])
    r = error(z)
    for _ in range(FINAL_LEVEL_ITERATIONS):
        if not np.all(np.isfinite(r)):
            break
        if np.sqrt(np.sum(r * r)) <= 0.1 * problem.terminal_tolerance:
            return float(z[0]), float(z[1]), nfev
        h = np.array([1e-5, 1e-5 * max(top, 1e-3)])
        jacobian = np.column_stack(
            [(error(z + np.eye(2)[k] * h[k]) - r) / h[k] for k in range(2)]
        )
        try:
            z = z - np.linalg.solve(jacobian, r)
        except np.linalg.LinAlgError:
            break
        if not (z[0] > 0 and 0.0 <= sign * z[1] <= top):
            break
        r = error(z)
    return None, None, nfev


#: s a lone last arc's moved level may arrive later than the schedule that holds the arc's
#: whole fin and ends on a pulse of the other sign, and still be kept (:func:`_warm_replan`).
#: A level spares the final seconds a pulse of hundredths of a second; a long lone arc trimmed
#: to the target pitch flies slower instead (a pitch-stable Fossen REMUS 100 that climbs at 12
#: deg on the nose-up limit, trimmed to 10 deg for its last 170 s, arrived 19 % after its
#: optimum, which holds the limit and pitches down in the last 0.5 s).
LEVEL_SLACK = 0.5


def _pulse_instead(problem, remaining, levels, whole, leveled: float):
    """
    Return ``(found, nfev)`` of the lone arc at its ``whole`` level and a last pulse.

    ``found`` is None unless that schedule is verified and arrives more than
    :data:`LEVEL_SLACK` before the ``leveled`` arc's duration (s).
    """
    head = levels if whole is None else whole
    if leveled <= LEVEL_SLACK:  # no schedule can arrive that much earlier
        return None, 0
    trial = np.array([head[0], -levels[0]])
    refined = _refine(problem, trial, np.append(remaining, 0.2))
    if not (reaches_target(problem, refined) and refined.t_f < leveled - LEVEL_SLACK):
        return None, refined.nfev
    kept, kept_levels = collapse_arcs(refined.x, trial, 1e-5)
    found, _ = _verified(problem, kept, kept_levels)
    return found, refined.nfev


def _warm_replan(problem, remaining, levels, level_final: bool = False, whole=None):
    """
    Refine the shifted schedule on ``problem`` and check it.

    With ``level_final`` a lone bang arc first moves its level (:func:`final_arc_level`); that
    schedule is kept unless the arc at its ``whole`` level (the level before the last arc's
    margin) and a last pulse of the other sign arrive more than :data:`LEVEL_SLACK` earlier.
    Returns ``(found, message, nfev)``: ``found`` is ``(arcs, controls, trajectory,
    terminal_error)`` or None, ``message`` why not.
    """
    nfev = 0
    message = 'no schedule left to refine'
    if level_final and remaining.size == 1 and not is_hold(levels[0]):
        duration, level, nfev = final_arc_level(problem, remaining[0], levels[0])
        if duration is not None:
            found, message = _verified(problem, np.array([duration]), np.array([level]))
            if found is not None:
                faster, used = _pulse_instead(problem, remaining, levels, whole, duration)
                return (found if faster is None else faster), '', nfev + used
        else:
            message = "the last arc's level did not reach the target"
    for candidate, candidate_levels in _warm_starts(remaining, levels, len(problem.constrained)):
        refined = _refine(problem, candidate_levels, candidate)
        nfev += refined.nfev
        if not reaches_target(problem, refined):
            message = (
                f'local solve missed the target (terminal error {refined.terminal_error:.3g})'
            )
            continue
        kept, kept_levels = collapse_arcs(refined.x, candidate_levels, 1e-5)
        found, message = _verified(problem, kept, kept_levels)
        if found is not None:
            return found, '', nfev
    return None, message, nfev


def _verified(problem, arcs, levels):
    """Return ``((arcs, levels, trajectory, error), '')`` if RK4 at half step confirms it."""
    try:
        trajectory, error, path_ok = verify_arcs(
            problem, arcs, levels, step=VERIFY_STEP_FRACTION * problem.accurate_step
        )
    except DivergenceError as exc:
        return None, str(exc)
    if error <= problem.terminal_tolerance and path_ok:
        return (arcs, levels, trajectory, float(error)), ''
    return None, f'verification failed (terminal error {error:.3g}, path ok {path_ok})'


def _replan_result(found, message, method, pitch_deg, nfev, started, warm_message=''):
    arcs, controls, trajectory, error = found
    return ReplanResult(
        success=True,
        message=message,
        method=method,
        arcs=arcs,
        controls=controls,
        switch_times=trajectory.switch_times,
        t_f=float(np.sum(arcs)),
        terminal_error=float(error),
        pitch_deg=float(pitch_deg),
        nfev=nfev,
        wall_time=time.perf_counter() - started,
        warm_message=warm_message,
        trajectory=trajectory,
    )
