"""
Wall time of the demo's PID tuning (``choose_controller``) and of each variant it tunes.

    .venv/bin/python bench/bench_tuning.py [--models paper,remus100] [--seed 0] [--paper-swarm]

For each model: the nominal surfacing plan from its start, then every variant the demo tunes
(``pid`` and ``feedforward_pid``, with and without the plan's pitch rate in the derivative)
one after the other with ``choose_controller``'s swarm (and with ``--paper-swarm`` also with
the paper's), then ``choose_controller`` as the demo runs it (variants in parallel threads).
Prints each variant's time, swarm iterations, closed-loop runs, ISE and gains, and the total;
kernels are loaded before any timing.
"""

import argparse
import time

from auv_bangbang.auv_models import make_model
from auv_bangbang.campaign import planner_request
from auv_bangbang.closed_loop import MissionSetup
from auv_bangbang.pid import Reference
from auv_bangbang.pid_tuning import choose_controller, CONTROLLER_SWARM, tune_pid
from auv_bangbang.planning import solve_surfacing


def reference_for(name):
    model = make_model(name)
    plan = solve_surfacing(planner_request(MissionSetup(model=name), model.start))
    return model, Reference.from_plan(plan)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--models', default='paper,remus100')
    parser.add_argument('--seed', type=int, default=0)
    parser.add_argument(
        '--paper-swarm',
        action='store_true',
        help="also tune every variant with the paper's swarm (30 particles, up to 60 iterations)",
    )
    args = parser.parse_args(argv)
    swarms = [('controller swarm', CONTROLLER_SWARM)]
    if args.paper_swarm:
        swarms.append(("paper's swarm", {'max_iterations': 60}))
    print(
        '| model | swarm | variant | time (s) | swarm iterations | closed-loop runs |'
        ' ISE (rad^2 s) | gains (kp, ki, kd) |'
    )
    print('|---|---|---|---|---|---|---|---|')
    for name in args.models.split(','):
        model, reference = reference_for(name)
        tune_pid(model, reference, max_iterations=1, n_particles=2, seed=0)  # load the kernels
        for label, swarm in swarms:
            total = 0.0
            for mode in ('pid', 'feedforward_pid'):
                for rate in (True, False):
                    started = time.perf_counter()
                    tuned = tune_pid(
                        model,
                        reference,
                        start=model.start,
                        mode=mode,
                        seed=args.seed,
                        reference_rate=rate,
                        **swarm,
                    )
                    elapsed = time.perf_counter() - started
                    total += elapsed
                    gains = ', '.join(f'{g:.1f}' for g in tuned.x)
                    variant = f'{mode}{" + plan rate" if rate else ""}'
                    print(
                        f'| {name} | {label} | {variant} | {elapsed:.2f} | {tuned.nit} |'
                        f' {tuned.nfev} | {tuned.ise:.3e} | {gains} |'
                    )
            print(f'| {name} | {label} | all four in sequence | {total:.2f} | | | | |')
        started = time.perf_counter()
        chosen = choose_controller(model, reference, start=model.start, seed=args.seed)
        elapsed = time.perf_counter() - started
        print(
            f'| {name} | controller swarm | choose_controller (threads): {chosen.mode}'
            f'{" + plan rate" if chosen.reference_rate else ""} | {elapsed:.2f} | | |'
            f' {chosen.ise:.3e} | |'
        )
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
