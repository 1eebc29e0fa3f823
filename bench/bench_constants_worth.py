"""
What the estimate of the constants costs the paper's drawn vehicles, and whether it is honest.

The paper campaign's draws (``montecarlo --model paper --guidance closed_loop``: seed 0, 10 %
uncertainty, a current within 5 cm/s, the default noise) flown offline by ``closed_loop``, in
one of these modes:

- ``estimate``: the guidance as it is.  At each replan that leads the switch, the first-order
  error of the estimate's switch time (the switch's sensitivities to the constants times the
  truth's relative offsets from the estimate) is divided by the standard deviation the lead
  uses; printed: its root mean square over all led replans and at the last one more than 1 s
  before the switch (a consistent filter: about 1).
- ``truth``: every replan plans on the truth's constants (the filter's state and current, no
  disturbance): what the replanning reaches when the constants are known.
- ``truth-before`` / ``truth-after``: only the replans before (after) the fin first flies
  nose-down plan on the truth's constants, the others on the estimate: which phase of the
  mission the estimate's error costs.

Printed: successes among the draws that can reach the band, the misses, the wall time.

    .venv/bin/python bench/bench_constants_worth.py [--mode estimate|truth|truth-before|
        truth-after] [--runs 200]
        [--first 0] [--workers 2]
"""

import argparse
from dataclasses import replace
import math
from multiprocessing import Pool
import time

from auv_bangbang.guidance import offline, switch_lead
from auv_bangbang.guidance.planning import request_model
from auv_bangbang.guidance.receding_horizon import flies_nose_down
from auv_bangbang.tools.campaign import CampaignConfig, draw_runs, prepare_setups, run_draw
from auv_bangbang.vehicle.models import make_model
import numpy as np


CONFIG = CampaignConfig(model='paper', runs=200, guidance=('closed_loop',))
# the draw flown in this process, the mode, and whether its fin has flown nose-down yet
_TRUTH = {'constants': (), 'errors': [], 'mode': 'truth', 'switched': False}
_solve_replan = offline.solve_replan
_spread = switch_lead.first_switch_spread


def _on_truth(request):
    """Replan on the truth's constants from the filter's state and current, in the mode's phase."""
    if _TRUTH['mode'] != 'truth':
        if flies_nose_down(request.arcs, request.controls, request.elapsed):
            _TRUTH['switched'] = True  # from now on, after the switch
        if _TRUTH['switched'] != (_TRUTH['mode'] == 'truth-after'):
            return _solve_replan(request)
    base = replace(request.base, constants=tuple(_TRUTH['constants']), disturbance=(0.0,) * 3)
    return _solve_replan(replace(request, base=base))


def _logged_spread(request, plan):
    """Return the switch's spread for a lead; log the estimate's switch-time error / sigma."""
    found = _spread(request, plan)
    if found is not None:  # the lead moves the constants by it
        gradient, _, sigma = found
        truth = make_model('paper').with_constants(_TRUTH['constants']).constants()
        estimate = request_model(request.base).constants()
        offsets = np.array([truth[n] / estimate[n] - 1.0 for n in request.lead_constants[0]])
        _TRUTH['errors'].append((float(plan['arcs'][0]), float(gradient @ offsets) / sigma))
    return found


def _fly(args):
    mode, setups, draw = args
    _TRUTH.update(constants=draw.truth_constants, errors=[], mode=mode, switched=False)
    offline.solve_replan = _on_truth if mode.startswith('truth') else _solve_replan
    switch_lead.first_switch_spread = _logged_spread if mode == 'estimate' else _spread
    row = run_draw(setups, CONFIG, draw)[0]
    return row, list(_TRUTH['errors'])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument(
        '--mode', default='estimate', choices=['estimate', 'truth', 'truth-before', 'truth-after']
    )
    parser.add_argument('--runs', type=int, default=200)
    parser.add_argument('--first', type=int, default=0)
    parser.add_argument('--workers', type=int, default=2)
    args = parser.parse_args()
    started = time.perf_counter()
    setups, _ = prepare_setups(CONFIG)
    draws = draw_runs(CONFIG, make_model('paper').uncertain_constants())
    chosen = draws[args.first:args.first + args.runs]
    with Pool(args.workers) as pool:
        flown = pool.map(_fly, [(args.mode, setups, d) for d in chosen], chunksize=1)
    reachable = [(row, errors) for row, errors in flown if row['t_f_star'] is not None]
    wins = sum(row['success'] for row, _ in reachable)
    print(
        f'paper closed_loop, mode {args.mode}, draws {args.first}-{args.first + len(chosen) - 1}: '
        f'{wins} of {len(reachable)} that reach the band succeed '
        f'({100.0 * wins / max(1, len(reachable)):.1f} %); '
        f'wall {time.perf_counter() - started:.0f} s'
    )
    for row, _ in reachable:
        if not row['success']:
            print(
                f'  miss: draw {row["run"]}, {row["pitch_at_surface_deg"]:.2f} deg, '
                f'{row["time_ratio"] or math.nan:.3f} of its optimum'
            )
    if args.mode == 'estimate':
        every = np.array([z for _, errors in flown for _, z in errors])
        last = np.array(
            [[z for ahead, z in errors if ahead > 1.0][-1] for _, errors in flown
             if any(ahead > 1.0 for ahead, _ in errors)]
        )
        for label, z in (('every led replan', every), ('the last > 1 s before the switch', last)):
            if z.size:
                print(
                    f'  switch-time error / sigma at {label}: n {z.size}, '
                    f'rms {math.sqrt(float(np.mean(z * z))):.2f}, '
                    f'median |.| {float(np.median(np.abs(z))):.2f}, mean {float(np.mean(z)):.2f}'
                )


if __name__ == '__main__':
    main()
