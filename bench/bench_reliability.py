"""
Reliability of the global search on random starts: every (start, seed) against a reference.

For each problem, ``--starts`` starts are drawn in its box (seeded), each solved with the default
settings at ``--seeds`` seeds and by a high-effort reference (twice the particles, every
structure up to 6 switches searched on its own, no early stops of the screens, more cuts, at
``--reference-seeds`` seeds: the fastest answer kept).  A pair
(start, seed) succeeds when its answer is within ``--tol`` (1e-4 s) of the best known final time
of its start (the reference's, or a default run's where that is faster: then the reference
missed it, and the count says how often).  Printed per problem: the share of pairs within the
tolerance, the largest gap, the median solve time and, for the paper's benchmarks where CasADi
is installed (``pip install -r requirements-bench.txt``), the median time of one local
CasADi/IPOPT solve (RK4 multiple shooting, 400 intervals, the naive guess of
``bench_solver.py``) on the same starts, each run among that start's solves, and the ratio of
the medians.

Boxes: ``vanderpol`` x0 in [0.5, 1.5]^2 (the paper's [1, 1] in the middle); ``rayleigh`` x0 in
[-6, -4]^2 (the paper's [-5, -5]); ``f8`` an angle of attack of 15-30 deg, the other states 0
(the paper's 26.7 deg); ``surfacing`` the ``paper`` vehicle (``--auv-model``) from 20-80 m at a
start pitch within +-10 deg, cruising, planned with ``planner_node``'s search.

    .venv/bin/python bench/bench_reliability.py [--problems vanderpol rayleigh f8 surfacing]
        [--starts 50] [--seeds 3] [--workers 2] [--reference-seeds 3] [--json FILE]
        [--reference EARLIER.json] [--option FIELD=VALUE ...]

The starts of a problem are those a whole run draws for it, whichever problems run.  ``--json``
keeps every answer and each start's reference; ``--reference`` reuses an earlier run's references
(the reference solves are most of the time), and ``--option`` changes the default settings, so
a setting is compared on the same starts against the same references in minutes.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
import json
import math
import os
import statistics
import sys
import time

import numpy as np


#: The high-effort reference's settings (SolverOptions fields), one structure at a time: every
#: number of switches up to ``REFERENCE_SWITCHES`` and both first signs, each searched alone.
REFERENCE = {
    'n_particles': 60,
    'max_iterations': 400,
    'stall_iterations': 20,
    'n_screen': 60,
    'screen_stall': 0,
    'n_cuts': 3,
    'parallel_starts': False,
    'screen_incumbent': False,
    'time_budget': None,
    'threads': 1,
}
REFERENCE_SWITCHES = 6

PROBLEMS = ('vanderpol', 'rayleigh', 'f8', 'surfacing')


def draw_starts(name: str, count: int, rng: np.random.Generator) -> list:
    """Return ``count`` starts of problem ``name`` drawn in its box (see the module docstring)."""
    if name == 'vanderpol':
        return [tuple(v) for v in rng.uniform(0.5, 1.5, size=(count, 2))]
    if name == 'rayleigh':
        return [tuple(v) for v in rng.uniform(-6.0, -4.0, size=(count, 2))]
    if name == 'f8':
        return [(math.radians(a), 0.0, 0.0) for a in rng.uniform(15.0, 30.0, size=count)]
    depth = rng.uniform(20.0, 80.0, size=count)
    pitch = rng.uniform(-10.0, 10.0, size=count)
    return [(float(d), math.radians(p)) for d, p in zip(depth, pitch)]


def build(name: str, start, auv_model: str):
    """Return (problem, default options) of one start."""
    from auv_bangbang.solver.benchmarks import make_problem
    from auv_bangbang.solver.options import SolverOptions

    if name != 'surfacing':
        return make_problem(name, start), SolverOptions()
    from auv_bangbang.guidance.planning import PLANNER_SEARCH
    from auv_bangbang.vehicle.models import make_model
    from auv_bangbang.vehicle.surfacing import max_pitch_for, surfacing_problem

    model = make_model(auv_model)
    x0 = model.start.copy()
    x0[5], x0[3] = start
    problem = surfacing_problem(model, start=x0, max_pitch_deg=max_pitch_for(auv_model))
    options = {k: v for k, v in PLANNER_SEARCH.items() if k != 'time_budget'}
    return problem, SolverOptions(**options)


def solve(job: tuple) -> dict:
    """
    Solve one job: (problem name, start, seed, 'default' or 'reference', auv model, changes).

    ``changes``: SolverOptions fields that replace the defaults of a 'default' job (a sweep).
    """
    from dataclasses import replace

    from auv_bangbang.solver.search import solve_bangbang

    name, start, seed, kind, auv_model, changes = job
    problem, options = build(name, start, auv_model)
    if kind == 'default' and changes:
        options = replace(options, **changes)
    started = time.perf_counter()
    if kind == 'reference':  # every structure searched on its own: the fastest answer
        best = {'t_f': float('inf'), 'n_switches': -1}
        for n in range(REFERENCE_SWITCHES + 1):
            for sign in (1, -1):
                one = replace(
                    options,
                    **REFERENCE,
                    initial_switches=n,
                    max_switches=n,
                    first_signs=(sign,),
                )
                result = solve_bangbang(problem, options=one, seed=seed)
                if result.success and result.t_f < best['t_f']:
                    best = {'t_f': float(result.t_f), 'n_switches': int(result.n_switches)}
        return {**best, 'time': time.perf_counter() - started}
    result = solve_bangbang(problem, options=options, seed=seed)
    return {
        't_f': float(result.t_f) if result.success else float('inf'),
        'n_switches': int(result.n_switches),
        'time': time.perf_counter() - started,
    }


def casadi(job: tuple):
    """Return one local CasADi/IPOPT solve's (t_f, seconds), or None without CasADi."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from bench_solver import casadi_local

    name, start = job
    return casadi_local(name, 'shooting', 400, x0=np.asarray(start, dtype=float))


def run(job: tuple):
    """Run one job: a CasADi solve (``('casadi', name, start)``) or one of :func:`solve`."""
    return casadi(job[1:]) if job[0] == 'casadi' else solve(job)


def warm(name: str) -> None:
    """Compile the problem's kernels in this process (not timed)."""
    from auv_bangbang.solver.search import solve_bangbang

    problem, _ = build(name, draw_starts(name, 1, np.random.default_rng(0))[0], 'paper')
    solve_bangbang(problem, seed=0, max_iterations=2, max_switches=1, initial_switches=1)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--problems', nargs='+', default=list(PROBLEMS), choices=PROBLEMS)
    parser.add_argument('--starts', type=int, default=50)
    parser.add_argument('--seeds', type=int, default=3, help='default-settings seeds per start')
    parser.add_argument('--reference-seeds', type=int, default=2)
    parser.add_argument('--tol', type=float, default=1e-4, help='s from the best known t_f')
    parser.add_argument('--draw-seed', type=int, default=0, help='seed of the starts')
    parser.add_argument('--auv-model', default='paper', choices=['paper', 'remus100'])
    parser.add_argument('--workers', type=int, default=2)
    parser.add_argument('--no-casadi', action='store_true')
    parser.add_argument('--json', metavar='FILE', help='write every answer here')
    parser.add_argument(
        '--reference',
        metavar='FILE',
        help="an earlier run's --json: its references are reused (the same starts)",
    )
    parser.add_argument(
        '--option',
        action='append',
        default=[],
        metavar='FIELD=VALUE',
        help='a SolverOptions field of the default runs, e.g. n_screen=8 (repeatable)',
    )
    args = parser.parse_args()
    changes = {}
    for item in args.option:
        field, _, value = item.partition('=')
        changes[field] = json.loads(value)
    # the starts of every problem, drawn in the order of a whole run: a problem run alone gets
    # the starts it gets in a whole run
    rng = np.random.default_rng(args.draw_seed)
    drawn = {name: draw_starts(name, args.starts, rng) for name in PROBLEMS}
    earlier = {}
    if args.reference:
        with open(args.reference) as f:
            earlier = json.load(f)
    report = {}
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for name in args.problems:
            list(pool.map(warm, [name] * args.workers))
            starts = drawn[name]
            wall = time.perf_counter()
            # each start's CasADi solve runs right after its default solves, so that a drift in
            # the machine's speed over the run weighs on both sides of the ratio alike
            with_casadi = name != 'surfacing' and not args.no_casadi
            jobs = []
            for s in starts:
                jobs += [
                    (name, s, seed, 'default', args.auv_model, changes)
                    for seed in range(args.seeds)
                ]
                jobs += [('casadi', name, s)] if with_casadi else []
            known = {
                tuple(r['start']): r['t_f'] for r in earlier.get(name, {}).get('references', [])
            }
            if not all(s in known for s in starts):
                known = {}
                jobs += [
                    (name, s, 1000 + seed, 'reference', args.auv_model, None)
                    for s in starts
                    for seed in range(args.reference_seeds)
                ]
            answers = list(pool.map(run, jobs))
            by_start = {
                s: {'default': [], 'reference': [{'t_f': known[s]}] if s in known else []}
                for s in starts
            }
            cas = []
            for job, answer in zip(jobs, answers):
                if job[0] == 'casadi':
                    cas.append(answer)
                else:
                    by_start[job[1]][job[3]].append(answer)
            rows, gaps, hits, missed_by_reference = [], [], 0, 0
            for s in starts:
                runs = by_start[s]
                reference = min(r['t_f'] for r in runs['reference'])
                best = min([reference] + [r['t_f'] for r in runs['default']])
                missed_by_reference += best < reference - args.tol
                for seed, r in enumerate(runs['default']):
                    gap = r['t_f'] - best
                    gaps.append(gap)
                    hits += gap <= args.tol
                    rows.append(
                        {
                            'start': list(s),
                            'seed': seed,
                            't_f': r['t_f'],
                            'best': best,
                            'n_switches': r['n_switches'],
                            'time': r['time'],
                        }
                    )
            times = [r['time'] for r in rows]
            cas_times = [c[1] for c in cas if c is not None and math.isfinite(c[0])]
            summary = {
                'pairs': len(rows),
                'within': hits,
                'share': hits / len(rows),
                'worst_gap': max(gaps),
                'median_time': statistics.median(times),
                'casadi_median_time': statistics.median(cas_times) if cas_times else None,
                'casadi_failed': sum(1 for c in cas if c is not None and not math.isfinite(c[0])),
                'reference_missed_best': missed_by_reference,
                'wall_time': time.perf_counter() - wall,
                'misses': [r for r in rows if r['t_f'] - r['best'] > args.tol],
                'options': changes,
                'rows': rows,
                'references': [
                    {'start': list(s), 't_f': min(r['t_f'] for r in by_start[s]['reference'])}
                    for s in starts
                ],
            }
            report[name] = summary
            ratio = (
                f'{summary["median_time"] / summary["casadi_median_time"]:.2f}'
                if summary['casadi_median_time']
                else '-'
            )
            cas_text = (
                f'{summary["casadi_median_time"]:.3f} s ({summary["casadi_failed"]} failed)'
                if summary['casadi_median_time']
                else '-'
            )
            print(
                f'{name:<10} within {args.tol:g} s: {hits}/{len(rows)} '
                f'({100 * summary["share"]:.1f} %), worst gap {summary["worst_gap"]:.2e} s, '
                f'median solve {summary["median_time"]:.3f} s, CasADi {cas_text}, ratio {ratio}, '
                f'reference beaten {missed_by_reference}x, {summary["wall_time"]:.0f} s',
                flush=True,
            )
            for miss in summary['misses'][:10]:
                print(
                    f'    miss: start {np.round(miss["start"], 4).tolist()} seed {miss["seed"]}: '
                    f'{miss["t_f"]:.6f} s ({miss["n_switches"]} switches) against '
                    f'{miss["best"]:.6f} s'
                )
    if args.json:
        with open(args.json, 'w') as f:
            json.dump(report, f, indent=1, default=float)


if __name__ == '__main__':
    main()
