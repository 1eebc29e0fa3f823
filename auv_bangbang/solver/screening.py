"""
Screening: many SLSQP runs of one structure from many starts, advanced in lockstep.

Each round's integrations (every run's new points, every finite-difference group with its own
shared step counts) go in one compiled call; the answers are those of
:func:`~.sqp.refine_arcs` run one start after the other, digit for digit.
"""

from __future__ import annotations

import numpy as np

from .batch import step_counts
from .integrate import is_compiled
from .slsqp import _exact_slsqp, _slsqp_kernel, _StallWatch
from .sqp import _answer, _difference_batches, _differences, ArcEvaluator, refine_arcs


__all__ = ['screen_arcs']


def screen_arcs(
    problem,
    controls,
    starts,
    step: float,
    *,
    max_iterations: int = 100,
    t_max=None,
    stall_iterations: int = 0,
    stall_above: float = np.inf,
    stall_at_cut: int = 0,
    ftol: float = 1e-12,
) -> list:
    """
    SLSQP (exact mode) from each of ``starts`` at one RK4 ``step`` (s), all in lockstep.

    The answers are those of ``refine_arcs(problem, controls, start, steps=(step,), ...)``
    for each start, digit for digit, in the order of ``starts``.  The SLSQP runs advance
    together and every round's integrations (the points they ask for, with each point's
    finite-difference group sharing its step counts) go in one compiled call, which on these
    small problems costs less than the Python of the calls one by one.  Without compiled
    dynamics or SLSQP's compiled step, the runs go one after the other.
    """
    controls = np.asarray(controls, dtype=float)
    starts = [np.asarray(z, dtype=float) for z in starts]
    kwargs = {
        'max_iterations': max_iterations,
        't_max': t_max,
        'stall_iterations': stall_iterations,
        'stall_above': stall_above,
        'stall_at_cut': stall_at_cut,
        'ftol': ftol,
    }
    if not starts or _slsqp_kernel is None or not is_compiled(problem.dynamics):
        return [refine_arcs(problem, controls, z, steps=(step,), **kwargs) for z in starts]
    first = ArcEvaluator(problem, controls, step)
    evaluators = [first] + [first.sibling() for _ in starts[1:]]
    lo, hi = problem.arc_bounds
    watches = [
        _StallWatch(ev, stall_iterations, stall_above, t_max, stall_at_cut)
        if stall_iterations > 0
        else None
        for ev in evaluators
    ]
    runs = [
        _exact_slsqp(ev, np.clip(z, lo, hi), lo, hi, t_max, max_iterations, ftol, watch)
        for ev, z, watch in zip(evaluators, starts, watches)
    ]
    propagate = evaluators[0]._propagate
    k = controls.size
    fd, upper = evaluators[0].fd_step, evaluators[0].upper
    index = evaluators[0].index
    answers = [None] * len(runs)
    asked = [(i, *next(run)) for i, run in enumerate(runs)]
    with np.errstate(all='ignore'):
        while asked:
            # this round's integrations: the points not cached (each alone, as
            # ArcEvaluator._value does), then each Jacobian's group of K + 1 (sharing steps)
            points, groups = [], []
            for i, kind, x in asked:
                if kind == 'value':  # a run asks only for what its evaluator has not cached
                    points.append((i, x))
                    continue
                value, jacobian = evaluators[i].needs(x)
                if value:
                    points.append((i, x))
                if jacobian:
                    groups.append((i, x))
            if points or groups:
                p, g = len(points), len(groups)
                rows = np.empty((p + g * (k + 1), k))
                if p:
                    rows[:p] = [x for _, x in points]
                if g:
                    batch, steps = _difference_batches(
                        np.array([x for _, x in groups]), fd, upper
                    )
                    rows[p:] = batch.reshape(-1, k)
                counts = step_counts(rows, step)
                shared = counts[p:].reshape(g, k + 1, k)
                shared[:] = shared.max(axis=1, keepdims=True)  # each group shares its steps
                x_all, viol_all, _ = propagate(rows, counts)
                errors = first.errors(x_all[:p])
                for j, (i, x) in enumerate(points):
                    evaluators[i].store_value(x.tobytes(), x_all[j], viol_all[j], errors[j])
                if g:
                    jacobians, gradients = _differences(
                        x_all[p:].reshape(g, k + 1, x_all.shape[1]),
                        viol_all[p:].reshape(g, k + 1),
                        steps,
                        index,
                    )
                    for j, (i, _) in enumerate(groups):
                        evaluators[i].store_derivatives(jacobians[j], gradients[j])
            still = []
            for i, _, _ in asked:
                try:
                    still.append((i, *next(runs[i])))
                except StopIteration as done:
                    answers[i] = _answer(evaluators[i], done.value, lo, hi, watches[i])
            asked = still
    return answers
