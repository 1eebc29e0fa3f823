"""
``auv-bangbang solve``, ``plan-surfacing`` and ``benchmarks``: the solver from the command line.

``solve vanderpol|rayleigh|f8 [--x0 a,b,...] [--seed N] [--json] [--plot FILE.png]`` prints the
structure, arcs, switch times, t_f, terminal error and wall time; ``plan-surfacing [--model
paper|remus100] [--depth 50] [--pitch 10]`` plans the minimum-time surfacing of an AUV model
(the same output); ``benchmarks [--seed N]`` solves the paper's three problems against the
verified optima.
"""

from __future__ import annotations

import json
import math

import numpy as np

from .common import _add_max_pitch, _load_options, _max_pitch, _parse_vector, CliError
from ...solver.benchmarks import BENCHMARKS, KNOWN_OPTIMA, make_problem
from ...solver.search import solve_bangbang


def _format_result(result) -> str:
    from ...vehicle.surfacing import control_label

    p = result.problem
    scale = p.control_scale
    unit = f' {p.control_unit}' if p.control_unit else ''
    lines = [
        f'problem: {p.name} ({p.description})',
        f'success: {result.success} - {result.message}',
    ]
    if result.n_switches >= 0:
        levels = (p.u_min, p.u_max)
        controls = ', '.join(  # a value other than the two levels: an extra structure's arc
            f'{u * scale:+g}{unit}' if u in levels or p.control_name != 'fin' else control_label(u)
            for u in result.controls
        )
        lines += [
            f'structure: {result.n_switches} switch(es), controls [{controls}]',
            'arcs (s): [' + ', '.join(f'{a:.7f}' for a in result.arcs) + ']',
            'switch times (s): [' + ', '.join(f'{t:.7f}' for t in result.switch_times) + ']',
            f't_f (s): {result.t_f:.7f}',
            f'terminal error: {result.terminal_error:.3e}',
        ]
    lines.append(f'wall time (s): {result.wall_time:.3f}   trajectory integrations: {result.nfev}')
    lines.append('structures tried (switches, first control, t_f):')
    for s in result.structures:
        t = f'{s["t_f"]:.7f}' if math.isfinite(s['t_f']) else 'none found'
        cut = f' (searched below {s["t_max"]:.4f} s)' if s.get('t_max') else ''
        lines.append(f'  N={s["n_switches"]} u0={s["first_control"]:+d}: {t}{cut}')
    return '\n'.join(lines)


def _cmd_solve(args) -> int:
    x0 = _parse_vector(args.x0, '--x0') if args.x0 is not None else None
    return _solve_and_report(make_problem(args.problem, x0=x0), args)


def _solve_and_report(problem, args, samples=None) -> int:
    """
    Solve, print text or JSON, optionally plot; exit status 0 only on success.

    ``samples`` (result -> dict) adds a ``samples`` entry to the JSON of a solved problem.
    """
    result = solve_bangbang(problem, options=_load_options(args.options), seed=args.seed)
    if args.json:
        data = result.to_dict()
        if samples is not None and result.success:
            data['samples'] = samples(result)
        print(json.dumps(data))
    else:
        print(_format_result(result))
    if args.plot and result.success:
        from ..plots import solution_plot

        solution_plot(result, args.plot)
        if not args.json:
            print(f'plot written to {args.plot}')
    return 0 if result.success else 1


def _cmd_plan_surfacing(args) -> int:
    from ...vehicle.models import make_model
    from ...vehicle.surfacing import surfacing_problem

    for label, value in (('--depth', args.depth), ('--pitch', args.pitch)):
        if not math.isfinite(value):
            raise CliError(f'{label} must be finite, got {value}')
    problem = surfacing_problem(
        make_model(args.model),
        depth=args.depth,
        pitch_deg=args.pitch,
        max_pitch_deg=_max_pitch(args),
    )
    return _solve_and_report(problem, args, samples=_surfacing_samples)


def _surfacing_samples(result) -> dict:
    """Return the plan's samples for JSON: t (s), state [u, w, q, theta, x, z], fin_deg."""
    from ...vehicle.dynamics import applied_fin

    times = result.sample_times(0.01)
    states = result.sample(times)
    controls = result.control_at(times)
    fins = np.array(controls, dtype=float)
    for control in np.unique(controls):  # a hold arc's fin is its law along the plan
        at = controls == control
        fins[at] = applied_fin(result.problem.dynamics, states[at], control)
    return {'t': times.tolist(), 'state': states.tolist(), 'fin_deg': np.degrees(fins).tolist()}


def _cmd_benchmarks(args) -> int:
    options = _load_options(args.options)
    header = (
        f'{"problem":<10} {"t_f (s)":>11} {"optimum":>10} {"diff":>9} {"N":>2} {"u0":>3} '
        f'{"term. err":>9} {"time (s)":>8}'
    )
    print(header)
    print('-' * len(header))
    ok = True
    for name in BENCHMARKS:
        r = solve_bangbang(make_problem(name), options=options, seed=args.seed)
        opt = KNOWN_OPTIMA[name]['t_f']
        hit = r.success and abs(r.t_f - opt) < 1e-4
        ok &= hit
        print(
            f'{name:<10} {r.t_f:>11.7f} {opt:>10.6f} {r.t_f - opt:>+9.1e} {r.n_switches:>2d} '
            f'{r.first_control:>+3d} {r.terminal_error:>9.1e} {r.wall_time:>8.2f}'
            + ('' if hit else '  <- not the global optimum')
        )
    return 0 if ok else 1


def add_parsers(sub) -> None:
    """Add the solve, plan-surfacing and benchmarks commands."""
    solve = sub.add_parser('solve', help='solve a built-in benchmark problem')
    solve.add_argument('problem', help=f'one of {", ".join(BENCHMARKS)}')
    solve.add_argument(
        '--x0', help="start state, comma-separated, in the problem's units (F8: rad)"
    )
    solve.add_argument('--seed', type=int, default=0, help='random seed (default 0)')
    solve.add_argument('--options', help='YAML file of solver options (see config/solver.yaml)')
    solve.add_argument('--json', action='store_true', help='print the result as one JSON object')
    solve.add_argument('--plot', metavar='FILE.png', help='draw states and control against time')
    solve.set_defaults(func=_cmd_solve)
    plan = sub.add_parser('plan-surfacing', help='minimum-time surfacing plan for an AUV model')
    plan.add_argument(
        '--model', default='paper', choices=['paper', 'remus100', 'fossen_remus100']
    )
    plan.add_argument('--depth', type=float, default=50.0, help='start depth (m, default 50)')
    plan.add_argument(
        '--pitch', type=float, default=10.0, help='pitch at the surface (deg, default 10)'
    )
    plan.add_argument('--seed', type=int, default=0)
    _add_max_pitch(plan)
    plan.add_argument('--options', help='YAML file of solver options')
    plan.add_argument('--json', action='store_true', help='print the result as one JSON object')
    plan.add_argument('--plot', metavar='FILE.png', help='draw fin, pitch, rate, speeds, x, depth')
    plan.set_defaults(func=_cmd_plan_surfacing)
    bench = sub.add_parser(
        'benchmarks', help="solve the paper's three benchmarks, compare with the optima"
    )
    bench.add_argument('--seed', type=int, default=0)
    bench.add_argument('--options', help='YAML file of solver options')
    bench.set_defaults(func=_cmd_benchmarks)
