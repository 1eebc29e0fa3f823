"""
SQP refinement of arc durations for a fixed switch structure (scipy SLSQP).

Two modes:

* ``exact`` (default): minimise ``t_f = sum(zeta)`` subject to the constrained
  terminal-state components equal to the target (equality constraints) and no
  path-bound violation (inequality).
* ``penalty``: minimise the paper's Eq. 13, ``sum(zeta) + rho * |x(t_f) - x_T|^2``
  (plus ``rho`` times the path violation), unconstrained but for the bounds.
  Its answer is biased: the terminal error settles where the penalty's slope
  balances the time saved.

Gradients come from forward differences evaluated as one batched, compiled RK4
call (all perturbed duration vectors share the step counts, so the result is
smooth in ``zeta``).  SLSQP itself is driven by :mod:`.slsqp`; many runs in lockstep are
:mod:`.screening`.
"""

from __future__ import annotations

import copy
import math

import numpy as np
from scipy.optimize import minimize, OptimizeResult

from .batch import shared_step_propagator
from .slsqp import _exact_slsqp, _run, _slsqp_kernel, _stall_callback, _StallWatch, _total


__all__ = [
    'ArcEvaluator',
    'correct_arcs',
    'penalty_fitness',
    'refine_arcs',
    'SQP_MODES',
]

SQP_MODES = ('exact', 'penalty')

_FLOAT = np.dtype(float)


PENALTY_FORMS = ('squared', 'norm')


def penalty_fitness(
    problem,
    x_final: np.ndarray,
    violation: np.ndarray,
    zeta: np.ndarray,
    weight: float,
    form: str = 'squared',
) -> np.ndarray:
    """
    Penalised cost of a batch; inf where the trajectory diverged.

    ``squared`` is Eq. 13: ``sum(zeta) + weight * (|e|^2 + violation)``.
    ``norm`` is the exact penalty ``sum(zeta) + weight * (|e| + sqrt(violation))``:
    a near miss of a better basin still scores better than an exact hit of a
    worse one, which a large squared weight hides.
    """
    err = (x_final - problem.target[None, :])[:, list(problem.constrained)]
    with np.errstate(all='ignore'):
        sq = np.sum(err * err, axis=1)
        if form == 'squared':
            cost = np.sum(zeta, axis=1) + weight * (sq + violation)
        elif form == 'norm':
            cost = np.sum(zeta, axis=1) + weight * (
                np.sqrt(sq) + np.sqrt(np.maximum(violation, 0.0))
            )
        else:
            raise ValueError(f'penalty form must be one of {PENALTY_FORMS}, got {form!r}')
    return np.where(np.isfinite(cost), cost, np.inf)


class ArcEvaluator:
    """Terminal state and its Jacobian w.r.t. arc durations, cached per point."""

    def __init__(self, problem, controls, max_step: float, fd_step: float = 1e-7):
        self.problem = problem
        self.controls = np.asarray(controls, dtype=float)
        self.max_step = float(max_step)
        self.fd_step = float(fd_step)
        self.upper = problem.arc_bounds[1]
        self.index = np.array(problem.constrained, dtype=int)
        self._target = problem.target[self.index]
        first = int(self.index[0]) if self.index.size else 0
        contiguous = np.array_equal(self.index, np.arange(first, first + self.index.size))
        self._take = slice(first, first + self.index.size) if contiguous else self.index
        self.nfev = 0
        self._key = self._jac_key = None
        self._propagate = shared_step_propagator(problem, self.controls, self.max_step)

    def sibling(self) -> 'ArcEvaluator':
        """Return an evaluator of the same structure and step with a cache of its own."""
        other = copy.copy(self)
        other.nfev = 0
        other._key = other._jac_key = None
        return other

    def _value(self, zeta):
        if zeta.__class__ is not np.ndarray or zeta.dtype != _FLOAT:
            zeta = np.asarray(zeta, dtype=float)
        key = zeta.tobytes()
        if key != self._key:
            x, viol, _ = self._propagate(zeta[None, :])
            self.store_value(key, x[0], viol[0])
        return zeta

    def _jacobian(self, zeta):
        zeta = self._value(zeta)
        if self._jac_key == self._key:
            return
        batch, steps = self.difference_batch(zeta)
        x, viol, _ = self._propagate(batch)
        self.store_jacobian(x, viol, steps)

    def needs_value(self, zeta) -> bool:
        """Return True when the terminal state at ``zeta`` is not cached."""
        return zeta.tobytes() != self._key

    def needs_jacobian(self, zeta) -> bool:
        """Return True when the Jacobian at ``zeta`` is not cached."""
        return self.needs(zeta)[1]

    def needs(self, zeta) -> tuple:
        """Return (value not cached, Jacobian not cached) at ``zeta``, in one look."""
        value = zeta.tobytes() != self._key
        return value, value or self._jac_key != self._key

    def store_value(self, key: bytes, x_final, violation, error=None):
        """
        Cache the integration of the point whose ``tobytes()`` is ``key``.

        ``error``: its terminal error, where the caller has it (:meth:`errors` of a batch).
        """
        self.nfev += 1
        self.x_final, self.violation = x_final, violation
        self._error = x_final[self._take] - self._target if error is None else error
        self._key, self._jac_key = key, None

    def errors(self, x_final):
        """Return the terminal errors of final states ``x_final`` (B, n), row for row."""
        return x_final[:, self._take] - self._target

    def difference_batch(self, zeta):
        """Return (batch (K + 1, K), steps (K,)): ``zeta`` and its forward-difference moves."""
        batch, steps = _difference_batches(zeta[None, :], self.fd_step, self.upper)
        return batch[0], steps[0]

    def store_jacobian(self, x, viol, steps):
        """Cache the Jacobian at the cached point from its :meth:`difference_batch` integrated."""
        jacobians, gradients = _differences(x[None], viol[None], steps[None], self.index)
        self.store_derivatives(jacobians[0], gradients[0])

    def store_derivatives(self, error_jacobian, violation_gradient):
        """Cache the error Jacobian (m, K) and violation gradient (K,) at the cached point."""
        self.nfev += error_jacobian.shape[1] + 1
        self._error_jacobian, self.dviol = error_jacobian, violation_gradient
        self._jac_key = self._key

    def values(self, zeta):
        """Return (terminal error, path violation) at ``zeta``; the error array is shared."""
        self._value(zeta)
        return self._error, self.violation

    def derivatives(self, zeta):
        """Return (error Jacobian (m, K), violation gradient (K,)) at ``zeta``, shared arrays."""
        self._jacobian(zeta)
        return self._error_jacobian, self.dviol

    def error(self, zeta) -> np.ndarray:
        self._value(zeta)
        return self._error.copy()

    def error_jacobian(self, zeta) -> np.ndarray:
        self._jacobian(zeta)
        return self._error_jacobian.copy()

    def violation_value(self, zeta) -> float:
        self._value(zeta)
        return float(self.violation)

    def violation_gradient(self, zeta) -> np.ndarray:
        self._jacobian(zeta)
        return self.dviol.copy()


def _difference_batches(base, fd_step: float, upper: float):
    """
    Return the forward-difference groups of the points ``base`` (G, K).

    ``batch`` (G, K + 1, K): each point, then that point with arc i moved by ``steps[:, i]``
    (``fd_step``, or ``-fd_step`` where the move would pass ``upper``); ``steps`` (G, K).
    """
    g, k = base.shape
    steps = np.where(base + fd_step <= upper, fd_step, -fd_step)
    batch = np.repeat(base[:, None, :], k + 1, axis=1)
    moved = batch[:, 1:, :].reshape(g, k * k)  # a view: the members after the point
    moved[:, :: k + 1] += steps  # its diagonal: member i + 1 moves arc i
    return batch, steps


def _differences(x, viol, steps, index):
    """
    Return the forward differences of :func:`_difference_batches` groups once integrated.

    ``x`` (G, K + 1, n) final states, ``viol`` (G, K + 1) path violations, ``steps`` (G, K);
    returns the Jacobians of the error components ``index`` (G, m, K) and the violation
    gradients (G, K).  Each group's first member is its point, integrated with the group's
    step counts so that all members share them.
    """
    jacobians = (x[:, 1:, index] - x[:, :1, index]) / steps[:, :, None]
    return jacobians.transpose(0, 2, 1), (viol[:, 1:] - viol[:, :1]) / steps


#: SLSQP's ftol for the passes before the last one of :func:`refine_arcs`.
COARSE_FTOL = 1e-9


def refine_arcs(
    problem,
    controls,
    zeta0,
    *,
    mode: str = 'exact',
    penalty_weight: float = 1e3,
    max_iterations: int = 100,
    ftol: float = 1e-12,
    lower=None,
    steps=None,
    t_max=None,
    stall_iterations: int = 0,
    stall_above: float = np.inf,
    stall_at_cut: int = 0,
    correct=False,
    give_up_above: float = np.inf,
) -> OptimizeResult:
    """
    SLSQP from ``zeta0`` for the arc sequence ``controls``.

    Runs SLSQP once per RK4 step size in ``steps`` (s), each from the previous
    answer; the default is ``8 * accurate_step`` (cheap, converges to within
    that step's integration error) then ``accurate_step`` (a few iterations).  Passes before
    the last stop at ``COARSE_FTOL`` at the finest: a step count that changes inside the line
    search makes the terminal state jump by about that much, and SLSQP then circles the
    answer to its iteration limit.
    ``t_max`` (s) adds the cut ``sum(zeta) <= t_max``.  ``stall_iterations`` > 0 (exact
    mode): stop once the infeasibility (terminal error and path violation,
    :func:`_stall_callback`), still above ``stall_above``, has not fallen by 10 % in that many
    iterations (a structure that cannot reach the target within the path bounds);
    ``stall_at_cut`` > 0 (with ``t_max``): also once the final time has sat at or above the cut
    for that many iterations in a row (:class:`~.slsqp._StallWatch`).
    ``correct`` (exact mode, two steps or more): where the previous pass converged
    (``'always'``: ended anywhere finite, for a warm start already near its optimum), the last
    step's pass is :func:`correct_arcs` with that pass's Jacobian (terminal error at most 1e-3
    tolerances), SLSQP only where that fails.  ``give_up_above`` (exact mode): a pass that
    fails with its terminal error above this ends the refinement (the next, finer step cannot
    close such a gap: it changes the trajectory by that step's integration error).  Returns an
    ``OptimizeResult`` with ``x`` (arc durations, s), ``t_f`` (s),
    ``terminal_error`` (RK4 at the last step size), ``violation``, ``nit``,
    ``nfev`` (trajectory integrations), ``success``, ``message``.
    """
    nit = nfev = 0
    zeta = np.asarray(zeta0, dtype=float)
    res = None
    if steps is None:
        steps = (8.0 * problem.accurate_step, problem.accurate_step)
    for i, step in enumerate(steps):
        if (
            correct
            and mode == 'exact'
            and i == len(steps) - 1
            and i > 0
            and (res.success or (correct == 'always' and np.isfinite(res.t_f)))
        ):
            fixed = correct_arcs(
                problem,
                controls,
                zeta,
                step,
                steps[i - 1],
                1e-3 * problem.terminal_tolerance,
                lower=lower,
            )
            nfev += fixed.nfev
            if fixed.success and (t_max is None or fixed.t_f <= t_max + 1e-9):
                fixed.nit += nit
                fixed.nfev = nfev
                return fixed
        res = _slsqp(
            problem,
            controls,
            zeta,
            step,
            mode,
            penalty_weight,
            max_iterations,
            ftol if i == len(steps) - 1 else max(ftol, COARSE_FTOL),
            lower,
            t_max,
            stall_iterations,
            stall_above,
            stall_at_cut,
        )
        nit += res.nit
        nfev += res.nfev
        zeta = res.x
        if not np.isfinite(res.t_f):
            break
        if mode == 'exact' and not res.success and res.terminal_error > give_up_above:
            break  # a finer step moves the answer by its integration error, not this far
    res.nit, res.nfev = nit, nfev
    return res


def correct_arcs(
    problem,
    controls,
    zeta0,
    step: float,
    jacobian_step: float,
    tol: float,
    max_iterations: int = 6,
    lower=None,
) -> OptimizeResult:
    """
    Restore the terminal constraints at RK4 ``step`` from arcs refined at a coarser one.

    Minimum-norm Newton steps ``zeta -= pinv(J) e``, with the Jacobian ``J`` of the terminal
    error taken once at ``jacobian_step`` (the coarse step the arcs were optimised with: the
    sensitivities barely depend on the step), one integration at ``step`` per iteration.  The
    arcs move by the integration error only, so ``t_f`` stays optimal to second order.
    ``success`` when the terminal error is at most ``tol`` and no path bound is violated;
    the result has the fields of :func:`refine_arcs`.
    """
    lo = problem.arc_bounds[0] if lower is None else float(lower)
    hi = problem.arc_bounds[1]
    zeta = np.clip(np.asarray(zeta0, dtype=float), lo, hi)
    coarse = ArcEvaluator(problem, controls, jacobian_step)
    fine = ArcEvaluator(problem, controls, step)
    with np.errstate(all='ignore'):
        jac = coarse.error_jacobian(zeta)
        if not np.all(np.isfinite(jac)):
            inverse = None
        else:
            inverse = np.linalg.pinv(jac)
        err = fine.error(zeta)
        nit = 0
        while inverse is not None and nit < max_iterations and np.all(np.isfinite(err)):
            if np.linalg.norm(err) <= tol:
                break
            zeta = np.clip(zeta - inverse @ err, lo, hi)
            err = fine.error(zeta)
            nit += 1
    error = float(np.linalg.norm(err)) if np.all(np.isfinite(err)) else float('inf')
    violation = fine.violation_value(zeta)
    success = error <= tol and violation <= 1e-10
    return OptimizeResult(
        x=zeta,
        t_f=float(np.sum(zeta)),
        terminal_error=error,
        violation=violation,
        nit=nit,
        nfev=coarse.nfev + fine.nfev,
        success=success,
        message='terminal constraints restored' if success else 'Newton correction failed',
    )


def _slsqp(
    problem,
    controls,
    zeta0,
    step,
    mode,
    penalty_weight,
    max_iterations,
    ftol,
    lower,
    t_max,
    stall_iterations=0,
    stall_above=np.inf,
    stall_at_cut=0,
):
    if mode not in SQP_MODES:
        raise ValueError(f'{problem.name}: SQP mode must be one of {SQP_MODES}, got {mode!r}')
    controls = np.asarray(controls, dtype=float)
    lo = problem.arc_bounds[0] if lower is None else float(lower)
    hi = problem.arc_bounds[1]
    zeta0 = np.clip(np.asarray(zeta0, dtype=float), lo, hi)
    ev = ArcEvaluator(problem, controls, step)
    k = zeta0.size
    bounds = [(lo, hi)] * k
    ones = np.ones(k)
    options = {'maxiter': max_iterations, 'ftol': ftol}
    cut = (
        []
        if t_max is None
        else [{'type': 'ineq', 'fun': lambda z: t_max - float(np.sum(z)), 'jac': lambda z: -ones}]
    )
    watch = (
        _StallWatch(ev, stall_iterations, stall_above, t_max, stall_at_cut)
        if mode == 'exact' and stall_iterations > 0
        else None
    )
    with np.errstate(all='ignore'):
        if mode == 'exact' and _slsqp_kernel is not None:
            res = _run(_exact_slsqp(ev, zeta0, lo, hi, t_max, max_iterations, ftol, watch))
        elif mode == 'exact':
            constraints = [{'type': 'eq', 'fun': ev.error, 'jac': ev.error_jacobian}] + cut
            if problem.has_path_bounds:
                constraints.append(
                    {
                        'type': 'ineq',
                        'fun': lambda z: -ev.violation_value(z),
                        'jac': lambda z: -ev.violation_gradient(z),
                    }
                )
            res = minimize(
                lambda z: float(np.sum(z)),
                zeta0,
                jac=lambda z: ones,
                method='SLSQP',
                bounds=bounds,
                constraints=constraints,
                options=options,
                callback=None if watch is None else _stall_callback(watch),
            )
        else:

            def fun(z):
                e = ev.error(z)
                return float(np.sum(z) + penalty_weight * (e @ e + ev.violation_value(z)))

            def jac(z):
                e = ev.error(z)
                return ones + penalty_weight * (
                    2.0 * e @ ev.error_jacobian(z) + ev.violation_gradient(z)
                )

            res = minimize(
                fun,
                zeta0,
                jac=jac,
                method='SLSQP',
                bounds=bounds,
                constraints=cut,
                options=options,
            )
    return _answer(ev, res, lo, hi, watch)


def _answer(ev, res, lo, hi, watch):
    """Build :func:`_slsqp`'s result from SLSQP's ``res`` (the fields of :func:`refine_arcs`)."""
    zeta = np.minimum(np.maximum(res.x, lo), hi)  # np.clip's values, without its wrappers
    with np.errstate(all='ignore'):
        err = ev.error(zeta)
        norm = math.sqrt(err.dot(err))  # np.linalg.norm's sum and root
    return OptimizeResult(
        x=zeta,
        t_f=_total(zeta),
        terminal_error=norm if math.isfinite(norm) else float('inf'),
        violation=ev.violation_value(zeta),
        nit=int(res.nit),
        nfev=ev.nfev,
        success=bool(res.success),
        message=watch.message if watch is not None and watch.stalled else str(res.message),
    )
