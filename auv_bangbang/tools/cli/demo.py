"""
``auv-bangbang demo``: the whole surfacing mission over ROS (:mod:`auv_bangbang.tools.demo`).

The guidance's controller by default; a simulated vehicle that is not the model with
``--truth-model`` (another model family), ``--truth-constants``, ``--current``, ``--noise``;
the research options of the replanning guidances as planner parameters.
"""

from __future__ import annotations

import math

from .common import (
    _add_guidance,
    _add_max_pitch,
    _add_servo,
    _guidance_options,
    _max_pitch,
    _parse_gains,
    _parse_vector,
    _servo,
    CliError,
)


def _cmd_demo(args) -> int:
    from ..demo import run_demo

    if not (math.isfinite(args.depth) and args.depth > 0):
        raise CliError(f'--depth must be a positive number, got {args.depth}')
    if args.rtf is None:
        args.rtf = _default_rtf(args)
    if not (math.isfinite(args.rtf) and 0.1 <= args.rtf <= 100):
        raise CliError(f'--rtf must be in [0.1, 100], got {args.rtf}')
    out = args.out or f'out/demo-{args.model}'
    planner = _demo_guidance(args)
    mode, tune, pid_parameters = _demo_controller(args)
    sim_parameters = _demo_truth(args)
    if args.free_running:
        sim_parameters['lockstep'] = False
        pid_parameters = {**pid_parameters, 'control_on_odometry': False}
    return run_demo(
        args.model,
        args.depth,
        args.rtf,
        out,
        mode=mode,
        tune=tune,
        seed=args.seed,
        print_fn=lambda line: print(line, flush=True),
        sim_parameters=sim_parameters,
        planner_parameters=planner,
        pid_parameters=pid_parameters,
        guidance=args.guidance,
    )


#: The demo's real-time factors: a replan takes 20-200 ms of wall time, which the vehicle
#: flies on the plan it replaces; at 10x that is up to 2 s of mission time (the REMUS mission
#: with its servo then arrived 8.4 % late, its fin travelling 202 deg; at 2x: 0.3 % and
#: 31 deg), so a replanning guidance flies at 2x and the plan-once scheme at 10x.
DEMO_RTF = {'replanning': 2.0, 'plan once': 10.0}


def _default_rtf(args) -> float:
    """Return the demo's real-time factor for its guidance (:data:`DEMO_RTF`)."""
    from ...guidance.presets import guidance_settings

    replans = guidance_settings(args.guidance).replans or (args.replan_period or 0) > 0
    return DEMO_RTF['replanning' if replans else 'plan once']


def _demo_controller(args) -> tuple:
    """
    Return the demo's (pid_node mode, whether to tune, pid_node parameters).

    The guidance's own controller unless ``--mode``, ``--gains`` or ``--no-tune`` say
    otherwise: a tuned one is chosen and tuned on the plan (mode auto), a fixed one flown.
    """
    from ...guidance.presets import controller_preset

    own = controller_preset(args.guidance)
    common = {}
    if args.gains is not None:
        kp, ki, kd = _parse_gains(args.gains)
        mode = args.mode or ('feedforward_pid' if own.tuned else own.mode)
        return mode, False, {**common, 'kp': kp, 'ki': ki, 'kd': kd, 'reference_rate': True}
    if own.tuned and not args.no_tune:
        return args.mode or 'auto', True, common
    mode = args.mode if args.mode not in (None, 'auto') else own.mode
    return mode, False, {**common, **own.parameters(), 'mode': mode}


def _demo_guidance(args) -> dict:
    """Return planner_node parameters of the demo's guidance."""
    options = _guidance_options(args)
    params = {'max_pitch_deg': _max_pitch(args) or 0.0}
    for name, value in options.items():
        if name == 'estimate_constants':
            value = 'on' if value else 'off'
        params[name] = value
    if args.estimate_constants == 'auto':
        params['estimate_constants'] = 'auto'
    return params


def _demo_truth(args) -> dict:
    """Return sim_node parameters of the demo's vehicle (checked here: a bad value exits 2)."""
    from ..campaign import NOISE_LEVELS
    from ...vehicle.models import make_model
    from ...vehicle.truth import SensorModel

    entries = list(args.truth_constants or [])
    make_model(args.truth_model or args.model).with_constants(entries)
    current = (
        [0.0, 0.0] if args.current is None else _parse_vector(args.current, '--current').tolist()
    )
    if len(current) != 2:
        raise CliError(f'--current takes NORTH,DOWN (m/s), got {args.current!r}')
    sensor = SensorModel(
        noise=NOISE_LEVELS[args.noise], latency=args.latency, seed=args.noise_seed
    )
    params = dict(_servo(args))
    if args.truth_model and args.truth_model != args.model:
        params['truth_model'] = args.truth_model
    if entries:
        params['truth_constants'] = entries
    if any(current):
        params['current'] = current
    if sensor.noisy:
        params.update(odom_noise=list(sensor.noise), noise_seed=sensor.seed)
    if sensor.latency:
        params['odom_latency'] = sensor.latency
    return params


def add_parsers(sub) -> None:
    """Add the demo command."""
    demo = sub.add_parser(
        'demo', help='the whole surfacing mission: sim_node, planner_node, pid_node over ROS'
    )
    demo.add_argument('--model', default='paper', choices=['paper', 'remus100'])
    demo.add_argument('--depth', type=float, default=50.0, help='start depth (m, default 50)')
    _add_max_pitch(demo)
    _add_servo(demo)
    demo.add_argument(
        '--rtf',
        type=float,
        help='real-time factor of the simulation (default 2 for a replanning guidance, whose '
        'replans take wall time, 10 for open_loop)',
    )
    demo.add_argument('--out', metavar='DIR', help='output directory (default out/demo-MODEL)')
    _add_guidance(demo, many=False)
    demo.add_argument(
        '--mode',
        choices=['auto', 'pid', 'feedforward', 'feedforward_pid'],
        help="pid_node mode (default: the guidance's controller, feedforward_pid for "
        'closed_loop; open_loop tunes it, auto: pid and feedforward_pid tuned and, of those '
        'whose simulated loop surfaces within a quarter degree of the closest, the one that '
        'tracks best)',
    )
    demo.add_argument(
        '--no-tune',
        action='store_true',
        help="fly the guidance's fixed gains, not tuned ones (open_loop: the paper model's)",
    )
    demo.add_argument(
        '--gains',
        metavar='KP,KI,KD',
        help='fly these pid_node gains (with --mode; default feedforward_pid), e.g. -3,0,0',
    )
    demo.add_argument(
        '--seed', type=int, default=0, help='seed of the PID tuning (the planner has its own)'
    )
    demo.add_argument(
        '--truth-model',
        choices=['paper', 'remus100', 'fossen_remus100'],
        help='the simulated vehicle is another model family (sim_node truth_model), e.g. '
        "fossen_remus100: Fossen's REMUS 100 under a planner on Prestero's (--model remus100)",
    )
    demo.add_argument(
        '--truth-constants',
        nargs='+',
        metavar='ENTRY',
        help="the simulated vehicle differs from the planner's model: sim_node truth_constants, "
        "e.g. M_uud*0.9 Z_ww=-144 (a montecarlo run's truth_constants replay it)",
    )
    demo.add_argument('--current', metavar='NORTH,DOWN', help='water current (m/s), e.g. 0,-0.03')
    demo.add_argument(
        '--noise',
        default='none',
        choices=['none', 'default'],
        help='odometry noise (default none)',
    )
    demo.add_argument('--noise-seed', type=int, default=0, help='seed of the odometry noise')
    demo.add_argument('--latency', type=float, default=0.0, help='odometry latency (s, default 0)')
    demo.add_argument(
        '--free-running',
        action='store_true',
        help='sim_node runs on its own clock and pid_node commands on its timer (lockstep and '
        'control_on_odometry off), as on a vehicle; best with --rtf 1',
    )
    demo.set_defaults(func=_cmd_demo)
