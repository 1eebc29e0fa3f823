"""Command line: ``auv-bangbang solve|plan-surfacing|benchmarks``.

``auv-bangbang solve vanderpol|rayleigh|f8 [--x0 a,b,...] [--seed N] [--json] [--plot FILE.png]``
prints the structure, arcs, switch times, t_f, terminal error and wall time.
``auv-bangbang plan-surfacing [--model paper|remus100] [--depth 50] [--pitch 10]`` plans the
minimum-time surfacing of an AUV model (same output contract).
``auv-bangbang benchmarks [--seed N]`` solves the paper's three problems and
prints them against the verified optima.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import fields

import numpy as np

from .benchmarks import BENCHMARKS, KNOWN_OPTIMA, make_problem
from .solver import SolverOptions, solve_bangbang

__all__ = ["main"]


class CliError(ValueError):
    """A bad command-line value; reported as one line, exit status 2."""


def _parse_vector(text: str) -> np.ndarray:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise CliError(f"--x0 must be comma-separated numbers, got {text!r}") from None
    if not values or not all(math.isfinite(v) for v in values):
        raise CliError(f"--x0 must hold finite numbers, got {text!r}")
    return np.asarray(values)


def _load_options(path):
    """SolverOptions from a YAML file: top-level keys, or ``solver:`` (see config/solver.yaml)."""
    if path is None:
        return SolverOptions()
    import yaml

    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
    except OSError as exc:
        raise CliError(f"cannot read options file {path}: {exc.strerror}") from None
    data = data.get("solver", data)
    known = {f.name for f in fields(SolverOptions)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise CliError(f"unknown solver option(s) in {path}: {', '.join(unknown)}")
    if "first_signs" in data:
        data["first_signs"] = tuple(data["first_signs"])
    return SolverOptions(**data)


def _format_result(result) -> str:
    p = result.problem
    scale = p.control_scale
    unit = f" {p.control_unit}" if p.control_unit else ""
    lines = [f"problem: {p.name} ({p.description})",
             f"success: {result.success} - {result.message}"]
    if result.n_switches >= 0:
        controls = ", ".join(f"{u * scale:+g}{unit}" for u in result.controls)
        lines += [f"structure: {result.n_switches} switch(es), controls [{controls}]",
                  "arcs (s): [" + ", ".join(f"{a:.7f}" for a in result.arcs) + "]",
                  "switch times (s): [" + ", ".join(f"{t:.7f}" for t in result.switch_times) + "]",
                  f"t_f (s): {result.t_f:.7f}",
                  f"terminal error: {result.terminal_error:.3e}"]
    lines.append(f"wall time (s): {result.wall_time:.3f}   trajectory integrations: {result.nfev}")
    lines.append("structures tried (switches, first control, t_f):")
    for s in result.structures:
        t = f"{s['t_f']:.7f}" if math.isfinite(s["t_f"]) else "none found"
        cut = f" (searched below {s['t_max']:.4f} s)" if s.get("t_max") else ""
        lines.append(f"  N={s['n_switches']} u0={s['first_control']:+d}: {t}{cut}")
    return "\n".join(lines)


def plot_result(result, path: str) -> None:
    """States and control against time (the paper's Figs. 2-4) to a PNG file."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = result.problem
    t = result.time_grid(600)
    x = result.sample(t)
    u = result.control_at(t)
    fig, axes = plt.subplots(p.n_states + 1, 1, sharex=True, figsize=(7, 1.8 * (p.n_states + 1)))
    for i, ax in enumerate(axes[:-1]):
        ax.plot(t, x[:, i] * p.state_scale[i])
        unit = f" ({p.state_units[i]})" if p.state_units[i] else ""
        ax.set_ylabel(p.state_names[i] + unit)
        ax.grid(True, alpha=0.3)
    axes[-1].step(t, u * p.control_scale, where="post", color="C3")
    axes[-1].set_ylabel(p.control_name + (f" ({p.control_unit})" if p.control_unit else ""))
    axes[-1].set_xlabel("time (s)")
    axes[-1].grid(True, alpha=0.3)
    axes[0].set_title(f"{p.name}: t_f = {result.t_f:.6f} s, {result.n_switches} switch(es)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _cmd_solve(args) -> int:
    x0 = _parse_vector(args.x0) if args.x0 is not None else None
    return _solve_and_report(make_problem(args.problem, x0=x0), args)


def _solve_and_report(problem, args) -> int:
    """Solve, print text or JSON, optionally plot; exit status 0 only on success."""
    result = solve_bangbang(problem, options=_load_options(args.options), seed=args.seed)
    if args.json:
        print(json.dumps(result.to_dict()))
    else:
        print(_format_result(result))
    if args.plot and result.success:
        plot_result(result, args.plot)
        if not args.json:
            print(f"plot written to {args.plot}")
    return 0 if result.success else 1


def _cmd_plan_surfacing(args) -> int:
    from .auv_models import make_model, surfacing_problem

    for label, value in (("--depth", args.depth), ("--pitch", args.pitch)):
        if not math.isfinite(value):
            raise CliError(f"{label} must be finite, got {value}")
    problem = surfacing_problem(make_model(args.model), depth=args.depth, pitch_deg=args.pitch)
    return _solve_and_report(problem, args)


def _cmd_benchmarks(args) -> int:
    options = _load_options(args.options)
    header = f"{'problem':<10} {'t_f (s)':>11} {'optimum':>10} {'diff':>9} {'N':>2} {'u0':>3} {'term. err':>9} {'time (s)':>8}"
    print(header)
    print("-" * len(header))
    ok = True
    for name in BENCHMARKS:
        r = solve_bangbang(make_problem(name), options=options, seed=args.seed)
        opt = KNOWN_OPTIMA[name]["t_f"]
        hit = r.success and abs(r.t_f - opt) < 1e-4
        ok &= hit
        print(f"{name:<10} {r.t_f:>11.7f} {opt:>10.6f} {r.t_f - opt:>+9.1e} {r.n_switches:>2d} "
              f"{r.first_control:>+3d} {r.terminal_error:>9.1e} {r.wall_time:>8.2f}"
              + ("" if hit else "  <- not the global optimum"))
    return 0 if ok else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="auv-bangbang",
                                     description="Time-optimal bang-bang control by IPSO-SQP.")
    sub = parser.add_subparsers(dest="command", required=True)
    solve = sub.add_parser("solve", help="solve a built-in benchmark problem")
    solve.add_argument("problem", help=f"one of {', '.join(BENCHMARKS)}")
    solve.add_argument("--x0", help="start state, comma-separated, in the problem's units (F8: rad)")
    solve.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    solve.add_argument("--options", help="YAML file of solver options (see config/solver.yaml)")
    solve.add_argument("--json", action="store_true", help="print the result as one JSON object")
    solve.add_argument("--plot", metavar="FILE.png", help="draw states and control against time")
    solve.set_defaults(func=_cmd_solve)
    plan = sub.add_parser("plan-surfacing", help="minimum-time surfacing plan for an AUV model")
    plan.add_argument("--model", default="paper", choices=["paper", "remus100"])
    plan.add_argument("--depth", type=float, default=50.0, help="start depth (m, default 50)")
    plan.add_argument("--pitch", type=float, default=10.0, help="pitch at the surface (deg, default 10)")
    plan.add_argument("--seed", type=int, default=0)
    plan.add_argument("--options", help="YAML file of solver options")
    plan.add_argument("--json", action="store_true", help="print the result as one JSON object")
    plan.add_argument("--plot", metavar="FILE.png", help="draw fin, pitch, rate, speeds, x, depth")
    plan.set_defaults(func=_cmd_plan_surfacing)
    bench = sub.add_parser("benchmarks", help="solve the paper's three benchmarks, compare with the optima")
    bench.add_argument("--seed", type=int, default=0)
    bench.add_argument("--options", help="YAML file of solver options")
    bench.set_defaults(func=_cmd_benchmarks)
    return parser


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (CliError, ValueError) as exc:
        print(f"auv-bangbang: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
