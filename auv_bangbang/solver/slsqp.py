"""
SLSQP driven directly: its compiled step in SciPy's own reverse-communication loop.

``scipy.optimize.minimize(method='SLSQP')`` wraps every evaluation in Python that costs more
than the step itself on these small problems.  :func:`_exact_slsqp` runs the same iterations
(checked against ``minimize`` by the tests) as a generator that asks its caller for values and
Jacobians, so :mod:`.sqp` drives one run and :mod:`.screening` many in lockstep.
:class:`_StallWatch` stops a run whose infeasibility has stagnated.
"""

from __future__ import annotations

import math

import numpy as np
import scipy
from scipy.optimize import OptimizeResult


__all__ = ['DIRECT_SLSQP_SCIPY']


#: SciPy releases whose private SLSQP step :func:`_exact_slsqp` drives the way their own
#: ``_minimize_slsqp`` does (checked against it by the tests); any other release uses
#: ``scipy.optimize.minimize`` throughout, with the same iterations, only slower.
DIRECT_SLSQP_SCIPY = ((1, 17),)


_slsqp_kernel = None

#: A final time within this of the cut (s) counts as on it (:class:`_StallWatch`'s ``at_cut``).
CUT_SLACK = 1e-9


if tuple(int(part) for part in scipy.__version__.split('.')[:2]) in DIRECT_SLSQP_SCIPY:
    from scipy.optimize._slsqplib import slsqp as _slsqp_kernel


def _total(x) -> float:
    """
    Return ``float(x.sum())`` of a small 1-D float array, to the last bit, without numpy's call.

    NumPy adds fewer than 8 values one after the other from 0, and more in 8 running sums
    combined pairwise (then the rest one by one); this does the same on a list.
    """
    v = x.tolist()
    n = len(v)
    if n < 8:
        total = 0.0
        for value in v:
            total += value
        return total
    r = v[:8]
    i, whole = 8, n - n % 8
    while i < whole:
        for j in range(8):
            r[j] += v[i + j]
        i += 8
    total = ((r[0] + r[1]) + (r[2] + r[3])) + ((r[4] + r[5]) + (r[6] + r[7]))
    for value in v[i:]:
        total += value
    return 0.0 + total  # numpy adds the sum to its identity: -0.0 comes out as 0.0


class _StallWatch:
    """
    Tell when SLSQP's infeasibility has stagnated above ``above`` for ``iterations`` iterations.

    The infeasibility is ``sqrt(|e|^2 + violation + excess^2)``: the terminal error, the path
    bounds' violation (squared excess integrated over time), so that a schedule that reaches the
    target only by breaking a path bound (an unbounded plan under a pitch bound) stalls too, and
    the final time's excess over the cut ``t_max`` (s), so that a run that sits on a schedule
    the cut excludes (the incumbent itself, screened from) stalls as well.  With ``at_cut`` > 0
    and a cut, a run whose final time has been at or above the cut (within ``CUT_SLACK``) for
    that many iterations in a row stops too (``message`` then says so): a pulse closed up onto
    the schedule the cut comes from, which SLSQP can circle to its iteration limit.
    Called once per SLSQP iteration with its iterate; ``stalled`` once it has said stop.
    """

    MESSAGE = 'infeasibility stalled: the structure does not reach the target from here'
    AT_CUT_MESSAGE = 'sat on the cut: no schedule faster than the cut from here'

    def __init__(self, ev, iterations: int, above: float, t_max=None, at_cut: int = 0):
        self.ev, self.iterations, self.above = ev, int(iterations), float(above)
        self.t_max = t_max
        self.at_cut = int(at_cut) if t_max is not None else 0
        self.on_cut = 0  # consecutive iterations with the final time at or above the cut
        self.errors = []
        self.earlier = math.nan  # min() of the errors before the last ``iterations``
        self.stalled = False
        self.message = self.MESSAGE

    def __call__(self, x) -> bool:
        e, violation = self.ev.values(x)
        errors, n = self.errors, self.iterations
        total = _total(x)
        excess = 0.0 if self.t_max is None else max(total - self.t_max, 0.0)
        errors.append(math.sqrt(float(e @ e) + max(float(violation), 0.0) + excess * excess))
        if len(errors) > n:
            # min(errors[:-n]) kept as it grows, the way min() folds it (a NaN first stays)
            older = errors[-n - 1]
            self.earlier = older if len(errors) == n + 1 or older < self.earlier else self.earlier
            self.stalled = errors[-1] > self.above and min(errors[-n:]) > 0.9 * self.earlier
        if self.at_cut:
            self.on_cut = self.on_cut + 1 if total >= self.t_max - CUT_SLACK else 0
            if self.on_cut >= self.at_cut and not self.stalled:
                self.stalled, self.message = True, self.AT_CUT_MESSAGE
        return self.stalled


def _stall_callback(watch: _StallWatch):
    """Return a ``scipy.optimize.minimize`` callback that halts SLSQP when ``watch`` says so."""

    def callback(intermediate_result):
        if watch(intermediate_result.x):
            raise StopIteration

    return callback


def _exact_slsqp(ev, zeta0, lo, hi, t_max, max_iterations, ftol, watch=None):
    """
    Minimise ``sum(zeta)`` subject to the terminal equalities, the cut and the path bound.

    The same iterations as ``scipy.optimize.minimize(method='SLSQP')`` with the constraints
    of :func:`_slsqp` (SLSQP's compiled step, called in scipy's reverse-communication loop),
    without the per-evaluation wrappers that cost more than the step itself on these small
    problems.  ``watch`` (a :class:`_StallWatch`, optional) is asked after every iteration.
    A generator: before each evaluation that ``ev`` has not cached it yields
    ``("value" | "jacobian", x)`` (a runner may fill ``ev``'s cache then, see
    :func:`screen_arcs`) and it returns the result.
    """
    x = np.array(zeta0, dtype=float)
    n = x.size
    meq = len(ev.index)
    path = ev.problem.has_path_bounds
    m = meq + (t_max is not None) + path
    xl, xu = np.full(n, float(lo)), np.full(n, float(hi))
    xl[~np.isfinite(xl)] = np.nan
    xu[~np.isfinite(xu)] = np.nan
    state = {
        'acc': ftol, 'alpha': 0.0, 'f0': 0.0, 'gs': 0.0, 'h1': 0.0, 'h2': 0.0, 'h3': 0.0,
        'h4': 0.0, 't': 0.0, 't0': 0.0, 'tol': 10.0 * ftol, 'exact': 0, 'inconsistent': 0,
        'reset': 0, 'iter': 0, 'itermax': int(max_iterations), 'line': 0, 'm': m, 'meq': meq,
        'mode': 0, 'n': n,
    }  # fmt: skip
    indices = np.zeros(max(m + 2 * n + 2, 1), dtype=np.int32)
    size = n * (n + 1) // 2 + 3 * m * n - (m + 5 * n + 7) * meq + 9 * m + 8 * n * n
    size += 35 * n + meq * meq + 28 + (2 * n * (n + 1) if m == meq else 0)
    buffer = np.zeros(max(size, 1))
    mult = np.zeros(max(1, m + 2 * n + 2))
    normals = np.zeros((max(1, m), n), order='F')
    values = np.zeros(max(1, m))
    gradient = np.ones(n)  # of the objective sum(zeta)

    def evaluate(total):
        error, violation = ev.values(x)
        values[:meq] = error
        if t_max is not None:
            values[meq] = t_max - total
        if path:
            values[m - 1] = -violation

    def differentiate():
        jacobian, violation_gradient = ev.derivatives(x)
        normals[:meq] = jacobian
        if t_max is not None:
            normals[meq] = -1.0
        if path:
            normals[m - 1] = -violation_gradient

    fx = _total(np.minimum(np.maximum(x, lo), hi))  # np.clip's values, without its wrappers
    if ev.needs_jacobian(x):
        yield 'jacobian', x
    differentiate()
    evaluate(_total(x))
    last = 0
    while True:
        _slsqp_kernel(state, fx, gradient, normals, values, x, mult, xl, xu, buffer, indices)
        mode = state['mode']
        if mode == 1:
            fx = _total(x)
            if ev.needs_value(x):
                yield 'value', x
            evaluate(fx)
        elif mode == -1:
            if ev.needs_jacobian(x):
                yield 'jacobian', x
            differentiate()
        if state['iter'] > last and watch is not None:
            if ev.needs_value(x):
                yield 'value', x
            if watch(x):
                break
        if abs(mode) != 1:
            break
        last = state['iter']
    return OptimizeResult(
        x=x,
        nit=state['iter'],
        success=state['mode'] == 0,
        message=(_EXIT_MESSAGES.get(state['mode'], f'SLSQP exit mode {state["mode"]}')),
    )


def _run(iterations):
    """Drive an :func:`_exact_slsqp` generator to its end, evaluating on demand; its result."""
    try:
        while True:
            next(iterations)
    except StopIteration as done:
        return done.value


#: SLSQP's exit modes (scipy's wording).
_EXIT_MESSAGES = {
    -1: 'Gradient evaluation required (g & a)',
    0: 'Optimization terminated successfully',
    1: 'Function evaluation required (f & c)',
    2: 'More equality constraints than independent variables',
    3: 'More than 3*n iterations in LSQ subproblem',
    4: 'Inequality constraints incompatible',
    5: 'Singular matrix E in LSQ subproblem',
    6: 'Singular matrix C in LSQ subproblem',
    7: 'Rank-deficient equality constraint subproblem HFTI',
    8: 'Positive directional derivative for linesearch',
    9: 'Iteration limit reached',
}
