"""
Whether a full-information fit would teach the paper's guidance more than its Kalman filter does.

Draws of the paper campaign (``montecarlo --model paper --guidance closed_loop``: seed 0, 10 %
uncertainty, a current within 5 cm/s, the default noise) are flown offline by ``closed_loop``.
At replans around the fin's first switch (two before the first replan that sees the fin
nose-down, that one, and the 1st, 2nd and 4th after it) the odometry the filter has taken so far
is fitted again: the maximum a posteriori of the uncertain constants (the filter's prior), the
start state and the current, the model flown from the start with the fin as paired, each sample
weighed by the odometry's noise (scipy ``least_squares``).

Printed per replan: mission time (``*``: the fin has been seen nose-down), the constants' NEES
of the filter's estimate and of the fit (both in the filter's covariance; 25 constants: about
25), and the error of the pitch each model predicts 3 s ahead from the vehicle's true state with
the fin held at -7 and at +7 deg (deg; the filter's model as the replan plans on it).

    .venv/bin/python bench/bench_estimator_fit.py [--draws 0,4,7,10,32,43,86] [--ahead 3]
"""

import argparse
from dataclasses import replace
import math
import time

from auv_bangbang.guidance import guidance as guidance_module, kalman
from auv_bangbang.guidance.offline import fly_mission, truth_model
from auv_bangbang.guidance.planning import request_model
from auv_bangbang.guidance.presets import constants_prior_for
from auv_bangbang.solver.integrate import rk4_steps
from auv_bangbang.tools.campaign import CampaignConfig, draw_runs, NOISE_LEVELS, prepare_setups
from auv_bangbang.vehicle.models import make_model
from auv_bangbang.vehicle.truth import SensorModel
import numpy as np
from scipy.optimize import least_squares


CONFIG = CampaignConfig(model='paper', runs=200, guidance=('closed_loop',))
STEP = 0.01  # s, the filter's integration step
CURRENT_SPREAD = 0.05  # m/s, the filter's prior on the current
_SAMPLES = []  # (stamp, state, fin) as the constants' filter took them
_REPLANS = []  # (stamp, seen nose-down, filter state, covariance, samples so far, model)
_add = kalman.StateFilter.add
_replan = guidance_module.Guidance.replan


def _logged_add(self, stamp, state, fin):
    if self.n_constants:
        _SAMPLES.append((float(stamp), np.array(state, dtype=float), float(fin)))
    return _add(self, stamp, state, fin)


def _logged_replan(self, stamp, state):
    answer = _replan(self, stamp, state)
    f = self.estimator.filter
    model = request_model(answer.request.base)
    _REPLANS.append((float(stamp), self.switched, f.x.copy(), f.covariance, len(_SAMPLES), model))
    return answer


def _flown(model, start, samples) -> np.ndarray:
    """Return the states ``model`` flies through from ``start``, the fin as paired."""
    out = [np.asarray(start, dtype=float)]
    for (t0, _, _), (t1, _, fin) in zip(samples, samples[1:]):
        n = max(1, int(math.ceil((t1 - t0) / STEP - 1e-9)))
        out.append(rk4_steps(model.dynamics, out[-1], fin, (t1 - t0) / n, n)[-1])
    return np.array(out)


def _with(nominal, names, changes, current):
    entries = [f'{n}*{1.0 + float(c)!r}' for n, c in zip(names, changes)]
    return nominal.with_constants(entries).with_current(*map(float, current))


def fit(nominal, names, samples, noise, prior, changes, current):
    """Return the MAP (relative changes, model) over ``samples``, from the given guess."""
    measured = np.array([s[1] for s in samples])
    k = len(names)

    def residuals(p):
        flown = _flown(_with(nominal, names, p[:k], p[-2:]), p[k:k + 6], samples)
        r = np.nan_to_num(((flown - measured) / noise).ravel(), nan=1e3, posinf=1e3, neginf=-1e3)
        return np.concatenate([r, p[:k] / prior, p[-2:] / CURRENT_SPREAD])

    guess = np.concatenate([changes, samples[0][1], current])
    scale = np.concatenate([np.full(k, prior), noise, [CURRENT_SPREAD] * 2])
    found = least_squares(residuals, guess, x_scale=scale, diff_step=1e-6, max_nfev=40)
    return found.x[:k], _with(nominal, names, found.x[:k], found.x[-2:])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument('--draws', default='0,4,7,10,32,43,86')
    parser.add_argument('--ahead', type=float, default=3.0, help='s of prediction')
    args = parser.parse_args()
    kalman.StateFilter.add = _logged_add
    guidance_module.Guidance.replan = _logged_replan
    setups, _ = prepare_setups(CONFIG)
    draws = draw_runs(CONFIG, make_model('paper').uncertain_constants())
    steps = int(round(args.ahead / STEP))
    for i in (int(v) for v in args.draws.split(',')):
        draw = draws[i]
        _SAMPLES.clear()
        _REPLANS.clear()
        setup = replace(
            setups['closed_loop'],
            truth_constants=draw.truth_constants,
            current=(0.0, draw.current_down),
            sensor=SensorModel(noise=NOISE_LEVELS['default'], seed=draw.noise_seed),
        )
        flown = fly_mission(setup, record=True)
        truth = truth_model(setup)
        nominal = make_model(setup.model, fin_limit=math.radians(setup.fin_limit_deg))
        nominal = nominal.with_constants(setup.model_constants)  # the planner's model
        names = nominal.uncertain_constants()
        factors = dict(e.split('*') for e in draw.truth_constants)
        true_changes = np.array([float(factors.get(n, 1.0)) - 1.0 for n in names])
        noise = np.maximum(np.asarray(setup.sensor.state_noise(), dtype=float), 1e-6)
        prior = constants_prior_for('paper')[0]
        times, states = np.asarray(flown['times']), np.asarray(flown['states'])
        seen = [j for j, r in enumerate(_REPLANS) if r[1]]
        first = seen[0] if seen else len(_REPLANS) - 1
        print(
            f'draw {i}: surfaced at {flown["pitch_at_surface_deg"]:.2f} deg in '
            f'{flown["surfacing_time"]:.2f} s'
        )
        for j in (first - 2, first - 1, first, first + 1, first + 2, first + 4):
            if not 0 <= j < len(_REPLANS):
                continue
            stamp, switched, x, covariance, n, estimate = _REPLANS[j]
            changes = x[-len(names):]
            current = x[-len(names) - 2:-len(names)]
            started = time.perf_counter()
            fitted, fitted_model = fit(
                nominal, names, _SAMPLES[:n], noise, prior, changes, current
            )
            wall = time.perf_counter() - started
            inverse = np.linalg.inv(covariance[-len(names):, -len(names):])
            nees = [float((c - true_changes) @ inverse @ (c - true_changes))
                    for c in (changes, fitted)]
            state = states[int(np.argmin(abs(times - stamp)))][:6]
            errors = []
            for fin in (-7.0, 7.0):
                ends = [rk4_steps(m.dynamics, state, math.radians(fin), STEP, steps)[-1][3]
                        for m in (truth, estimate, fitted_model)]
                errors.append(f'fin {fin:+.0f}: filter {math.degrees(ends[1] - ends[0]):+.2f} '
                              f'fit {math.degrees(ends[2] - ends[0]):+.2f}')
            print(
                f'  {stamp - _REPLANS[0][0]:6.2f}{"*" if switched else " "}  NEES filter '
                f'{nees[0]:5.1f} fit {nees[1]:5.1f}  ' + '  '.join(errors)
                + f'  ({wall:.1f} s)', flush=True
            )


if __name__ == '__main__':
    main()
