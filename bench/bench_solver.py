"""
Benchmark of the IPSO-SQP solver on the paper's problems (prints a table; no asserts).

For each benchmark over N seeds: global-optimum hit rate, median / max wall time of the full
structure search, median trajectory integrations; side by side a plain multi-start SLSQP
baseline (random starts, the optimal structure given, same time as the median IPSO-SQP search)
and, if installed (``pip install -r requirements-bench.txt``), one local CasADi + IPOPT solve
from a naive guess (structure free: u in [u_min, u_max]): RK4 multiple shooting with 400
intervals (the reference the ratio column divides by) and trapezoidal collocation with 100.

    .venv/bin/python bench/bench_solver.py [--seeds 20] [--problems vanderpol,rayleigh,f8]
        [--threads 1]
"""

from __future__ import annotations

import argparse
import statistics
import time

from auv_bangbang.solver.benchmarks import KNOWN_OPTIMA, make_problem
from auv_bangbang.solver.search import solve_bangbang
from auv_bangbang.solver.sqp import refine_arcs
import numpy as np


def ipso_sqp(name, seeds, threads=1):
    opt = KNOWN_OPTIMA[name]['t_f']
    problem = make_problem(name)
    solve_bangbang(
        problem, seed=0, max_iterations=2, max_switches=1, initial_switches=1
    )  # compile
    hits, times, nfev = 0, [], []
    for seed in range(seeds):
        r = solve_bangbang(problem, seed=seed, threads=threads)
        hits += bool(r.success and abs(r.t_f - opt) < 1e-4)
        times.append(r.wall_time)
        nfev.append(r.nfev)
    return hits, statistics.median(times), max(times), statistics.median(nfev)


def multistart_slsqp(name, seeds, budget):
    """Run SLSQP (exact mode) from random starts on the optimal structure for `budget` s."""
    known = KNOWN_OPTIMA[name]
    problem = make_problem(name)
    controls = problem.controls(len(known['arcs']) - 1, known['first_sign'])
    lo, hi = problem.arc_bounds
    hits, starts = 0, []
    for seed in range(seeds):
        rng = np.random.default_rng(seed)
        t0, n, hit = time.perf_counter(), 0, False
        while time.perf_counter() - t0 < budget and not hit:
            r = refine_arcs(problem, controls, lo + rng.random(controls.size) * (hi - lo))
            n += 1
            hit = (
                r.terminal_error <= problem.terminal_tolerance and abs(r.t_f - known['t_f']) < 1e-4
            )
        hits += hit
        starts.append(n)
    return hits, statistics.median(starts)


def casadi_rhs(name):
    """Return the problem's right-hand side written for CasADi (the compiled model's equations)."""
    import casadi as ca

    def f(xk, uk):
        if name == 'vanderpol':
            return ca.vertcat(xk[1], -xk[0] - (xk[0] ** 2 - 1) * xk[1] + uk)
        if name == 'rayleigh':
            return ca.vertcat(xk[1], -xk[0] + xk[1] * (1.4 - 0.14 * xk[1] ** 2) + 4 * uk)
        x1, x2, x3 = xk[0], xk[1], xk[2]
        return ca.vertcat(
            -0.877 * x1
            + x3
            - 0.088 * x1 * x3
            + 0.47 * x1**2
            - 0.019 * x2**2
            - x1**2 * x3
            + 3.846 * x1**3
            - 0.215 * uk
            + 0.28 * x1**2 * uk
            + 0.47 * x1 * uk**2
            + 0.63 * uk**3,
            x3,
            -4.208 * x1
            - 0.396 * x3
            - 0.47 * x1**2
            - 3.564 * x1**3
            - 20.967 * uk
            + 6.265 * x1**2 * uk
            + 46 * x1 * uk**2
            + 61.4 * uk**3,
        )

    return f


def casadi_local(name, method='shooting', n_intervals=400, x0=None):
    """
    One IPOPT solve of the free-time problem from a naive guess; (t_f, seconds) or None.

    ``shooting``: multiple shooting, one RK4 step per interval (400 intervals); ``collocation``:
    trapezoidal collocation (pass ``n_intervals``).  The guess: the state held at the start,
    u = 0, t_f = 5 s.  The time covers the solve (IPOPT and CasADi's evaluations), not building
    the problem.  ``x0``: another start (default the paper's).
    """
    try:
        import casadi as ca
    except ImportError:
        return None
    problem = make_problem(name, x0)
    f = casadi_rhs(name)
    n = problem.n_states
    opti = ca.Opti()
    x = opti.variable(n, n_intervals + 1)
    u = opti.variable(1, n_intervals)
    tf = opti.variable()
    h = tf / n_intervals
    if method == 'shooting':  # one RK4 step as an SX function, mapped over the intervals
        xs, us, hs = ca.SX.sym('x', n), ca.SX.sym('u'), ca.SX.sym('h')
        k1 = f(xs, us)
        k2 = f(xs + hs / 2 * k1, us)
        k3 = f(xs + hs / 2 * k2, us)
        k4 = f(xs + hs * k3, us)
        step = ca.Function('rk4', [xs, us, hs], [xs + hs / 6 * (k1 + 2 * k2 + 2 * k3 + k4)])
        ends = step.map(n_intervals)(x[:, :-1], u, ca.repmat(h, 1, n_intervals))
        opti.subject_to(x[:, 1:] == ends)
    else:
        for k in range(n_intervals):
            xk, uk = x[:, k], u[k]
            opti.subject_to(x[:, k + 1] == xk + h / 2 * (f(xk, uk) + f(x[:, k + 1], uk)))
    opti.subject_to(x[:, 0] == problem.x0)
    opti.subject_to(x[:, -1] == problem.target)
    opti.subject_to(opti.bounded(problem.u_min, u, problem.u_max))
    opti.subject_to(opti.bounded(0.1, tf, 50))
    opti.minimize(tf)
    opti.set_initial(tf, 5.0)
    opti.set_initial(x, np.repeat(problem.x0[:, None], n_intervals + 1, axis=1))
    opti.solver('ipopt', {'print_time': False}, {'print_level': 0, 'max_iter': 3000})
    t0 = time.perf_counter()
    try:
        sol = opti.solve()
        value = float(sol.value(tf))
    except RuntimeError:
        value = float('nan')
    return value, time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--seeds', type=int, default=20)
    ap.add_argument('--problems', default='vanderpol,rayleigh,f8')
    ap.add_argument(
        '--threads', type=int, default=1, help='SolverOptions.threads (the same answers)'
    )
    args = ap.parse_args()
    rows = []
    for name in args.problems.split(','):
        hits, med, worst, nfev = ipso_sqp(name, args.seeds, args.threads)
        ms_hits, ms_starts = multistart_slsqp(name, args.seeds, budget=med)
        shooting = casadi_local(name, 'shooting', 400)
        collocation = casadi_local(name, 'collocation', 100)
        rows.append((name, hits, med, worst, nfev, ms_hits, ms_starts, shooting, collocation))
    print(
        f'IPSO-SQP full structure search, {args.seeds} seeds, default options, '
        f'{args.threads} thread{"s" if args.threads > 1 else ""}'
    )
    print(
        '| problem | optimum t_f | IPSO-SQP hits | median / max time (s) | median integrations '
        '| multi-start SLSQP hits (same time, structure given) | median starts '
        '| CasADi+IPOPT RK4 shooting (400): t_f, time (s) | IPSO-SQP / shooting '
        '| CasADi+IPOPT collocation (100): t_f, time (s) |'
    )
    print('|---|---|---|---|---|---|---|---|---|---|')
    for name, hits, med, worst, nfev, ms_hits, ms_starts, shooting, collocation in rows:

        def text(cas):
            return 'not installed' if cas is None else f'{cas[0]:.4f}, {cas[1]:.2f}'

        ratio = '' if shooting is None else f'{med / shooting[1]:.2f}'
        print(
            f'| {name} | {KNOWN_OPTIMA[name]["t_f"]:.6f} | {hits}/{args.seeds} | {med:.2f} / '
            f'{worst:.2f} '
            f'| {nfev:.0f} | {ms_hits}/{args.seeds} | {ms_starts:.0f} | {text(shooting)} '
            f'| {ratio} | {text(collocation)} |'
        )


if __name__ == '__main__':
    main()
