"""
``auv-bangbang montecarlo``: a Monte-Carlo campaign (:mod:`auv_bangbang.tools.campaign`).

Prints the table (or ``--json``), and with ``--out`` writes ``runs.csv``, ``campaign.json``
and the figures.
"""

from __future__ import annotations

import json
import sys

from .common import (
    _add_guidance,
    _add_max_pitch,
    _add_servo,
    _guidance_options,
    _max_pitch,
    _parse_gains,
    _servo,
    CliError,
)


def _campaign_tracker(args):
    """Return the campaign's controller: None (each guidance's own), 'tune', or a tuple."""
    if args.gains is None:
        return None
    if args.gains == 'tune':
        return 'tune'
    return (args.pid_mode, *_parse_gains(args.gains), args.reference_rate == 'on')


def _cmd_montecarlo(args) -> int:
    from ..campaign import CampaignConfig, PITCH_TOLERANCE_DEG, run_campaign, TIME_TOLERANCE

    if args.workers is not None and args.workers < 1:
        raise CliError(f'--workers must be >= 1, got {args.workers}')
    if args.scheduler is not None and not args.scheduler.strip():
        raise CliError('--scheduler needs an address such as tcp://HOST:8786')
    config = CampaignConfig(
        model=args.model,
        depth=args.depth,
        runs=args.runs,
        seed=args.seed,
        uncertainty=args.uncertainty,
        current=args.current,
        noise=args.noise,
        latency=args.latency,
        guidance=tuple(args.guidance),
        tracker=_campaign_tracker(args),
        guidance_options=_guidance_options(args),
        max_pitch_deg=_max_pitch(args) or 0.0,
        truth_model=args.truth_model if args.truth_model != args.model else None,
        **_servo(args),
    )
    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=config.runs, desc=f'{config.model} campaign', unit='run', file=sys.stderr)

    def progress(done, total):
        if bar is not None:
            bar.update(done - bar.n)

    try:
        result = run_campaign(
            config,
            workers=args.workers,
            scheduler=args.scheduler,
            progress=progress,
            tuning_seed=args.seed,
        )
    finally:
        if bar is not None:
            bar.close()
    if args.out:
        _write_campaign(result, args.out, PITCH_TOLERANCE_DEG, TIME_TOLERANCE)
    if args.json:
        print(json.dumps(result))
    else:
        print(_campaign_table(result))
        if args.out:
            print(
                f'written: {args.out}/runs.csv, {args.out}/campaign.json, '
                f'{args.out}/pitch_vs_time.png, '
                f'{args.out}/success_by_coefficient.png'
            )
    return 0


def _campaign_table(result) -> str:
    c = result['config']

    def pct(v):
        return '-' if v is None else f'{100 * v:.1f} %'

    def num(v, fmt='.3f'):
        return '-' if v is None else format(v, fmt)

    vehicles = f' flying {c["truth_model"]}' if c.get('truth_model') else ''
    lines = [
        f'{c["model"]}{vehicles} from {c["depth"]:g} m, {c["runs"]} runs, seed {c["seed"]}: '
        f'coefficients x U[1 -/+ {c["uncertainty"]:g}], vertical current '
        f'U[-/+ {c["current"]:g}] m/s, noise {c["noise"]}, latency {c["latency"]:g} s'
        + (f', |pitch| <= {c["max_pitch_deg"]:g} deg' if c.get('max_pitch_deg') else ''),
    ]
    if c.get('guidance_options'):
        options = ', '.join(f'{k} {v}' for k, v in c['guidance_options'].items())
        lines.append(f'research options of the replanning guidances: {options}')
    for name, t in (result.get('controllers') or {}).items():
        origin = 'tuned once on the nominal plan' if t.get('ise') is not None else 'given'
        lines.append(
            f'{name} controller ({origin}; nominal t_f {t["nominal_t_f"]:.3f} s): {t["mode"]}, '
            f'kp {t["gains"]["kp"]:.2f} ki {t["gains"]["ki"]:.2f} kd {t["gains"]["kd"]:.2f}, '
            f'reference rate {"on" if t["reference_rate"] else "off"}'
            + (
                f', pitch filtered over {t["pitch_filter_tau"]:g} s'
                if t.get('pitch_filter_tau')
                else ''
            )
        )
    lines += [
        '',
        f'{"guidance":<16} {"success":>8} {"surfaced":>8} {"feasible":>8} {"succ/feas":>9}  '
        f'{"|pitch err| deg med/p95/max":>28}  {"time / t_f* med/p95/max":>24}  '
        f'{"fin travel deg med/p95":>22}  {"failed replans med/max":>22}  '
        f'{"learned error med/p95":>21}',
    ]
    for name, g in result['by_guidance'].items():
        pe, tr = g['pitch_error_deg'], g['time_ratio']
        travel = g.get('fin_travel_deg') or {'median': None, 'p95': None}
        failed = g.get('replan_failures') or {'median': None, 'max': None}
        learned = g.get('learned_error') or {'median': None, 'p95': None}
        lines.append(
            f'{name:<16} {pct(g["success_rate"]):>8} {pct(g["surfaced_rate"]):>8} '
            f'{pct(g["truth_feasible_rate"]):>8} {pct(g["success_rate_feasible"]):>9}  '
            f'{" / ".join(num(pe[k], ".2f") for k in ("median", "p95", "max")):>28}  '
            f'{num(tr["median"]) + " / " + num(tr["p95"]) + " / " + num(tr["max"]):>24}  '
            f'{num(travel["median"], ".0f") + " / " + num(travel["p95"], ".0f"):>22}  '
            f'{num(failed["median"], ".0f") + " / " + num(failed["max"], ".0f"):>22}  '
            f'{num(learned["median"], ".4f") + " / " + num(learned["p95"], ".4f"):>21}'
        )
    lines.append(f'\nwall time {result["wall_time"]:.1f} s')
    return '\n'.join(lines)


def _write_campaign(result, out, pitch_tolerance, time_tolerance) -> None:
    import csv
    from pathlib import Path

    from ..plots import campaign_by_coefficient, campaign_scatter

    folder = Path(out)
    folder.mkdir(parents=True, exist_ok=True)
    rows = result['rows']
    (folder / 'campaign.json').write_text(json.dumps(result, indent=1) + '\n')
    factor_names = list(rows[0]['factors']) if rows else []
    scalar = [k for k in rows[0] if k not in ('factors', 'truth_constants')] if rows else []
    with open(folder / 'runs.csv', 'w', newline='') as handle:
        writer = csv.writer(handle)
        writer.writerow(scalar + ['truth_constants'] + [f'factor_{n}' for n in factor_names])
        for r in rows:
            writer.writerow(
                [r[k] for k in scalar]
                + [' '.join(r['truth_constants'])]
                + [r['factors'][n] for n in factor_names]
            )
    guidance = result['config']['guidance']
    c = result['config']
    vehicles = f' flying {c["truth_model"]}' if c.get('truth_model') else ''
    title = (
        f'{c["model"]}{vehicles}, {c["runs"]} runs: coefficients x '
        f'U[1 -/+ {c["uncertainty"]:g}], current U[-/+ {c["current"]:g}] m/s, noise {c["noise"]}'
    )
    campaign_scatter(
        rows, guidance, folder / 'pitch_vs_time.png', pitch_tolerance, time_tolerance, title=title
    )
    campaign_by_coefficient(rows, guidance, folder / 'success_by_coefficient.png', title=title)


def add_parsers(sub) -> None:
    """Add the montecarlo command."""
    mc = sub.add_parser(
        'montecarlo', help='a Monte-Carlo campaign of missions on vehicles that are not the model'
    )
    mc.add_argument('--model', default='paper', choices=['paper', 'remus100'])
    mc.add_argument(
        '--truth-model',
        choices=['paper', 'remus100', 'fossen_remus100'],
        help="the vehicles' model family, if not --model's: the draws perturb its uncertain "
        "constants, e.g. fossen_remus100 (Fossen's REMUS 100) under --model remus100",
    )
    mc.add_argument('--depth', type=float, default=50.0, help='start depth (m, default 50)')
    mc.add_argument('--runs', type=int, default=200, help='missions (default 200)')
    mc.add_argument(
        '--seed', type=int, default=0, help='seed of the draws (same seed: same vehicles)'
    )
    mc.add_argument(
        '--uncertainty',
        type=float,
        default=0.1,
        help='every hydrodynamic coefficient and the thrust times U[1-u, 1+u] (default 0.1)',
    )
    mc.add_argument(
        '--current', type=float, default=0.05, help='vertical current U[-c, c] m/s (default 0.05)'
    )
    mc.add_argument(
        '--noise',
        default='default',
        choices=['default', 'none'],
        help='odometry noise (default: depth 0.05 m, pitch 0.2 deg, u and w 0.02 m/s, '
        'q 0.1 deg/s, x 0.5 m)',
    )
    mc.add_argument('--latency', type=float, default=0.0, help='odometry latency (s, default 0)')
    _add_guidance(mc, many=True)
    _add_max_pitch(mc)
    _add_servo(mc)
    mc.add_argument(
        '--gains',
        metavar='KP,KI,KD|tune',
        help="PID gains flown by every guidance (default: each guidance's own controller, a "
        "tuned one tuned once on the nominal plan); 'tune': every guidance's tuned so",
    )
    mc.add_argument(
        '--pid-mode',
        default='feedforward_pid',
        choices=['pid', 'feedforward', 'feedforward_pid'],
        help='controller of --gains (default feedforward_pid)',
    )
    mc.add_argument(
        '--reference-rate',
        default='on',
        choices=['on', 'off'],
        help="the derivative includes the plan's pitch rate (default on; not with --gains tune)",
    )
    mc.add_argument('--workers', type=int, help='local process pool size (default: all cores)')
    mc.add_argument(
        '--scheduler', metavar='tcp://HOST:PORT', help='run on this Dask distributed scheduler'
    )
    mc.add_argument(
        '--json', action='store_true', help='print the summary and the runs as one JSON object'
    )
    mc.add_argument(
        '--out', metavar='DIR', help='write runs.csv, campaign.json and the plots there'
    )
    mc.add_argument('--quiet', action='store_true', help='no progress bar')
    mc.set_defaults(func=_cmd_montecarlo)
