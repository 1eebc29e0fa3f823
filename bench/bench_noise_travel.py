"""
What the fin travels through odometry noise: the pitch filter and the replans' hold bandwidth.

The nominal mission of ``closed_loop`` flown offline (lockstep, the model's fin servo) once
noise-free and at several noise seeds of the default odometry noise, for each combination of
the controller's complementary pitch filter (``pitch_filter_tau``, s; 0: the measured pitch)
and the replans' hold-arc bandwidth (``replan_hold_bandwidth``, rad/s; 0: the first plan's).
Printed per variant: surfaced at, pitch at the surface, fin travel (deg), failed replans, for
the noise-free run and the mean over the noisy ones; the plan's own fin travel beside them.

    .venv/bin/python bench/bench_noise_travel.py [--model remus100] [--seeds 0 1 2]
        [--taus 0 0.5] [--bandwidths 0 0.7]
"""

import argparse
from dataclasses import replace
import time

from auv_bangbang.guidance.offline import fly_mission, MissionSetup, planner_request, truth_model
from auv_bangbang.guidance.planning import solve_surfacing
from auv_bangbang.vehicle.truth import DEFAULT_NOISE, SensorModel
import numpy as np


def flight(setup: MissionSetup) -> tuple:
    """Return (surfaced at s or nan, pitch deg or nan, fin travel deg, failed replans)."""
    r = fly_mission(setup)
    if not r['surfaced']:
        return float('nan'), float('nan'), r['fin_travel_deg'], r['replan_failures']
    return (
        r['surfacing_time'],
        r['pitch_at_surface_deg'],
        r['fin_travel_deg'],
        r['replan_failures'],
    )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--model', default='remus100', choices=['paper', 'remus100'])
    parser.add_argument('--seeds', type=int, nargs='+', default=[0, 1, 2])
    parser.add_argument('--taus', type=float, nargs='+', default=[0.0, 0.5])
    parser.add_argument('--bandwidths', type=float, nargs='+', default=[0.0, 0.7])
    args = parser.parse_args()
    base = MissionSetup.preset('closed_loop', model=args.model)
    plan = solve_surfacing(planner_request(base, truth_model(base).start))
    own = np.degrees(np.sum(np.abs(np.diff(np.concatenate([[0.0], plan['fins']])))))
    print(
        f'{args.model} closed_loop, plan t_f {plan["t_f"]:.3f} s, its own fin travel '
        f'{own:.1f} deg; noise seeds {args.seeds}; '
        f'columns: surfaced at s, pitch deg, fin travel deg, failed replans'
    )
    print(f'{"tau s":>6} {"bw rad/s":>8}  {"noise-free":<32} {"default noise (mean)":<32} wall')
    for tau in args.taus:
        for bandwidth in args.bandwidths:
            started = time.perf_counter()
            setup = replace(
                base,
                tracker=replace(base.tracker, pitch_filter_tau=tau),
                guidance=replace(base.guidance, replan_hold_bandwidth=bandwidth),
            )
            clean = flight(setup)
            noisy = np.array(
                [
                    flight(replace(setup, sensor=SensorModel(noise=DEFAULT_NOISE, seed=seed)))
                    for seed in args.seeds
                ]
            )
            mean = np.nanmean(noisy, axis=0) if np.isfinite(noisy[:, 0]).any() else noisy[0]
            lost = int(np.sum(~np.isfinite(noisy[:, 0])))
            print(
                f'{tau:6g} {bandwidth:8g}  '
                f'{clean[0]:8.3f} {clean[1]:6.2f} {clean[2]:7.1f} {clean[3]:4.0f}      '
                f'{mean[0]:8.3f} {mean[1]:6.2f} {mean[2]:7.1f} {mean[3]:4.1f}'
                + (f' ({lost} not surfaced)' if lost else '      ')
                + f'  {time.perf_counter() - started:.0f} s',
                flush=True,
            )


if __name__ == '__main__':
    main()
