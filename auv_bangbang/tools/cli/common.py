"""
What the commands share: errors, vector options, the solver options file, the guidance options.

A :class:`CliError` is a bad value: ``main`` prints it as one line and exits 2.
"""

from __future__ import annotations

from dataclasses import fields
import math
from typing import Optional

import numpy as np

from ...solver.options import SolverOptions


class CliError(ValueError):
    """A bad command-line value; reported as one line, exit status 2."""


#: Options whose value is a comma-separated vector (it may start with a minus sign).
VECTOR_OPTIONS = ('--x0', '--current', '--gains')


def _parse_vector(text: str, option: str = '--x0') -> np.ndarray:
    try:
        values = [float(v) for v in text.split(',') if v.strip()]
    except ValueError:
        raise CliError(f'{option} must be comma-separated numbers, got {text!r}') from None
    if not values or not all(math.isfinite(v) for v in values):
        raise CliError(f'{option} must hold finite numbers, got {text!r}')
    return np.asarray(values)


def _join_vector_values(argv):
    """``--x0 -1,2`` as ``--x0=-1,2``: argparse takes a value starting with '-' for an option."""
    out, i = [], 0
    while i < len(argv):
        arg = argv[i]
        if (
            arg in VECTOR_OPTIONS
            and i + 1 < len(argv)
            and argv[i + 1].startswith('-')
            and len(argv[i + 1]) > 1
            and (argv[i + 1][1].isdigit() or argv[i + 1][1] == '.')
        ):
            out.append(f'{arg}={argv[i + 1]}')
            i += 2
            continue
        out.append(arg)
        i += 1
    return out


def _load_options(path):
    """Read SolverOptions from a YAML file: top-level keys, or ``solver:`` (config/solver.yaml)."""
    if path is None:
        return SolverOptions()
    import yaml

    try:
        with open(path, encoding='utf-8') as fh:
            data = yaml.safe_load(fh) or {}
    except OSError as exc:
        raise CliError(f'cannot read options file {path}: {exc.strerror}') from None
    data = data.get('solver', data)
    known = {f.name for f in fields(SolverOptions)}
    unknown = sorted(set(data) - known)
    if unknown:
        raise CliError(f'unknown solver option(s) in {path}: {", ".join(unknown)}')
    if 'first_signs' in data:
        data['first_signs'] = tuple(data['first_signs'])
    return SolverOptions(**data)


def _max_pitch(args) -> Optional[float]:
    """Return the pitch bound (deg) of ``--max-pitch-deg`` on ``--model`` (None: none)."""
    from ...vehicle.surfacing import is_pitch_bound, max_pitch_for

    value = args.max_pitch_deg
    if not is_pitch_bound(value):
        raise CliError(f'--max-pitch-deg must be in [0, 90) deg (0: no bound), got {value}')
    return max_pitch_for(args.model, value)


def _parse_gains(text: str) -> tuple:
    """Return ``--gains KP,KI,KD`` as three floats; raises CliError with the reason."""
    gains = _parse_vector(text, '--gains')
    if gains.size != 3:
        raise CliError(f'--gains takes KP,KI,KD, got {text!r}')
    return tuple(float(g) for g in gains)


def _add_servo(parser) -> None:
    """Add the simulated vehicle's fin servo options (default: the model's)."""
    parser.add_argument(
        '--fin-time-constant',
        type=float,
        metavar='S',
        help="the fin servo's first-order lag (s; 0: an ideal fin; default the model's: "
        'remus100 0.1, paper 0)',
    )
    parser.add_argument(
        '--fin-rate-limit',
        type=float,
        metavar='DEG_S',
        help="the fin servo's rate limit (deg/s; 0: none, the default)",
    )


def _servo(args) -> dict:
    """Return the servo options given (fin_time_constant s, fin_rate_limit_deg_s); checked."""
    from ...vehicle.actuator import FinActuator

    out = {}
    if args.fin_time_constant is not None:
        out['fin_time_constant'] = args.fin_time_constant
    if args.fin_rate_limit is not None:
        out['fin_rate_limit_deg_s'] = args.fin_rate_limit
    try:
        FinActuator(out.get('fin_time_constant', 0.0), out.get('fin_rate_limit_deg_s', 0.0))
    except ValueError as exc:
        raise CliError(str(exc)) from None
    return out


def _add_max_pitch(parser) -> None:
    parser.add_argument(
        '--max-pitch-deg',
        type=float,
        default=None,
        help='keep |pitch| within this along the plan, riding the bound on a hold arc (deg; '
        "0: no bound; default: the model's, 30 on remus100, none on paper)",
    )


def _add_guidance(parser, many: bool) -> None:
    """Add ``--guidance`` and the research options of the replanning guidances."""
    from ...guidance.presets import DEFAULT_GUIDANCE, GUIDANCE, PRESETS

    presets = ', '.join(PRESETS)
    if many:
        parser.add_argument(
            '--guidance',
            nargs='+',
            default=list(PRESETS),
            choices=GUIDANCE,
            metavar='NAME',
            help=f'guidances flown on the same draws, each with its own controller (default: '
            f'{" ".join(PRESETS)}); presets {presets}, research variants '
            f'{", ".join(g for g in GUIDANCE if g not in PRESETS)} (docs/guidance.md)',
        )
    else:
        parser.add_argument(
            '--guidance',
            default=DEFAULT_GUIDANCE,
            choices=GUIDANCE,
            metavar='NAME',
            help=f'open_loop: plan once and track with a PID tuned on the plan (the paper); '
            f'closed_loop (default): replan every second from the Kalman-filtered state on '
            f'what the filter learns, a low-gain pitch loop; research variants: '
            f'{", ".join(g for g in GUIDANCE if g not in PRESETS)} (docs/guidance.md)',
        )
    research = parser.add_argument_group(
        'research options',
        "change the replanning guidances' settings (default: the guidance's own; "
        'docs/guidance.md)',
    )
    research.add_argument('--replan-period', type=float, help='s of mission time between replans')
    research.add_argument(
        '--replan-freeze', type=float, help='no replans in the last s before the planned surfacing'
    )
    research.add_argument(
        '--estimator',
        choices=['none', 'kalman', 'constants'],
        help='what replans start from and plan on',
    )
    research.add_argument(
        '--state-filter',
        choices=['on', 'off'],
        help='with --estimator none or constants: replans start from the Kalman-filtered odometry',
    )
    research.add_argument(
        '--attribute-disturbance',
        choices=['on', 'off'],
        help="explain the Kalman filter's disturbance by changes of the uncertain constants at "
        'one state (when the filter does not estimate them)',
    )
    research.add_argument(
        '--estimate-constants',
        choices=['auto', 'on', 'off'],
        help='the Kalman filter estimates the uncertain constants as states (auto: on for '
        'remus100, off for paper)',
    )
    research.add_argument(
        '--pitch-relax-deg',
        type=float,
        help='replans aim at the nearest reachable pitch, up to this far off (deg), when the '
        'target pitch is out of reach',
    )
    research.add_argument(
        '--replan-global',
        choices=('on', 'off'),
        help='replans also run the global search and keep the faster plan (default: the '
        "model's, on for paper)",
    )
    research.add_argument(
        '--first-arc-relax-deg',
        type=float,
        help="replans on the plan's first, nose-up arc aim at the nearest reachable pitch up "
        "to this far off (deg; default: the model's, 8 on paper)",
    )
    research.add_argument(
        '--switch-lead',
        type=float,
        help='replans advance the first switch by this many standard deviations of its time '
        "(default: the model's, 0.5 on paper, else 0: off)",
    )
    research.add_argument(
        '--replan-lookahead',
        type=float,
        help='replans start from the state the plan in force reaches this long (s) after the '
        "odometry, and fly that stretch of it first (default: the model's, 0.5 on paper when the "
        'switch is led, else 0)',
    )
    research.add_argument(
        '--final-arc-margin-deg',
        type=float,
        help='replans plan their last arc this far inside the fin limit (deg; the model '
        'default: remus100 3, paper 0)',
    )
    research.add_argument(
        '--replan-hold-bandwidth',
        type=float,
        help="the replans' hold-arc pitch law (rad/s; 0: the first plan's, 2)",
    )


def _guidance_options(args) -> dict:
    """Return the research options given, as GuidanceSettings fields (checked: CliError)."""
    from ...guidance.presets import guidance_settings

    on_off = {'on': True, 'off': False, None: None}
    options = {
        'replan_period': args.replan_period,
        'replan_freeze': args.replan_freeze,
        'estimator': args.estimator,
        'state_filter': on_off[args.state_filter],
        'attribute_disturbance': on_off[args.attribute_disturbance],
        'estimate_constants': (
            None if args.estimate_constants in (None, 'auto') else args.estimate_constants == 'on'
        ),
        'pitch_relax_deg': args.pitch_relax_deg,
        'final_arc_margin_deg': args.final_arc_margin_deg,
        'replan_hold_bandwidth': args.replan_hold_bandwidth,
        'replan_global': on_off[args.replan_global],
        'first_arc_relax_deg': args.first_arc_relax_deg,
        'switch_lead': args.switch_lead,
        'replan_lookahead': args.replan_lookahead,
    }
    options = {k: v for k, v in options.items() if v is not None}
    try:
        guidance_settings('closed_loop', **options)
    except ValueError as exc:
        raise CliError(str(exc)) from None
    return options
