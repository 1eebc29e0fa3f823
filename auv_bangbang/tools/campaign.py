"""
Monte-Carlo campaigns: many missions, each on a vehicle drawn at random, flown offline.

A campaign is a list of :class:`Draw` (per run: a factor for every uncertain constant of the
model, a vertical current, a noise seed) made from one seed, so the same seed gives the same
vehicles whatever the guidance.  Each draw is one task: the truth optimum ``t_f*`` (the
planner's own solve on the drawn vehicle, its current included, from the true start; where the
target pitch is out of the vehicle's reach, the fastest surfacing at the reachable pitch nearest
it within ``PITCH_TOLERANCE_DEG``: :func:`~auv_bangbang.guidance.offline.vehicle_optimum`) and one
mission per guidance (:func:`~auv_bangbang.guidance.offline.fly_mission`, the nodes' loop).  Tasks
run on a local process pool (default: all cores) or on a Dask distributed cluster; results are
plain rows, so both give the same table.

A run succeeds when the vehicle surfaces with the pitch within ``PITCH_TOLERANCE_DEG`` of the
target and in at most ``TIME_TOLERANCE`` times ``t_f*``.
"""

from __future__ import annotations

from concurrent.futures import as_completed, ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
import math
import multiprocessing
import os
import time
from typing import Callable, Optional, Sequence, Union

import numpy as np

from ..control.tracking import TrackerSettings
from ..guidance.offline import (
    fly_mission,
    MissionSetup,
    planner_request,
    truth_actuator,
    truth_model,
    vehicle_optimum,
)
from ..guidance.planning import solve_surfacing
from ..guidance.presets import controller_preset, GUIDANCE, guidance_settings, GuidanceSettings
from ..vehicle.surfacing import is_pitch_bound, max_pitch_for
from ..vehicle.truth import DEFAULT_NOISE, SensorModel


__all__ = [
    'CampaignConfig',
    'Draw',
    'draw_runs',
    'prepare_setups',
    'run_draw',
    'run_campaign',
    'summarize',
    'PITCH_TOLERANCE_DEG',
    'TIME_TOLERANCE',
    'NOISE_LEVELS',
]

PITCH_TOLERANCE_DEG = 2.0
TIME_TOLERANCE = 1.05
NOISE_LEVELS = {'none': (0.0,) * 6, 'default': DEFAULT_NOISE}

_GUIDANCE_OPTIONS = frozenset(GuidanceSettings.__dataclass_fields__)


@dataclass(frozen=True)
class CampaignConfig:
    """
    Hold a campaign's settings.

    ``uncertainty`` u: every uncertain constant times an independent factor uniform in [1 - u, 1 +
    u]; ``current`` c: a vertical current uniform in [-c, c] m/s; ``noise``: ``none`` or
    ``default`` (:data:`~auv_bangbang.vehicle.truth.DEFAULT_NOISE`); ``latency`` (s) of the
    odometry; ``guidance``: the guidances flown on every draw
    (:data:`~auv_bangbang.guidance.presets.GUIDANCE`), each with its own controller; ``tracker``:
    the controller instead, for every guidance: (mode, kp, ki, kd, reference_rate), or ``'tune'``
    (chosen and tuned once on the nominal plan, as the demo does; None: each guidance's own,
    :func:`~auv_bangbang.guidance.presets.controller_preset`, a tuned one tuned so);
    ``guidance_options``: :class:`~auv_bangbang.guidance.presets.GuidanceSettings` fields set on
    every guidance that replans (research options); ``max_pitch_deg``: |pitch| bound of every plan
    and of the truth optimum (None: the model's default,
    :func:`~auv_bangbang.vehicle.surfacing.max_pitch_for`; 0: none); ``fin_time_constant`` (s)
    and ``fin_rate_limit_deg_s``: every vehicle's fin servo (None: the model's);
    ``truth_model``: the vehicles' model family (None: the planner's ``model``), whose uncertain
    constants the draws perturb.
    """

    model: str = 'paper'
    depth: float = 50.0
    runs: int = 200
    seed: int = 0
    uncertainty: float = 0.1
    current: float = 0.05
    noise: str = 'default'
    latency: float = 0.0
    guidance: tuple = ('open_loop', 'closed_loop')
    target_pitch_deg: float = 10.0
    tracker: Union[None, str, tuple] = None
    guidance_options: dict = field(default_factory=dict)
    max_pitch_deg: Optional[float] = None  # None: the model's default
    fin_time_constant: Optional[float] = None  # s; None: the model's (remus100 0.1, paper 0)
    fin_rate_limit_deg_s: Optional[float] = None  # deg/s; None: the model's; 0: none
    truth_model: Optional[str] = None  # the vehicles' model family; None: the planner's

    def __post_init__(self):
        from ..vehicle.models import TRUTH_MODELS

        checks = [
            (
                self.model in TRUTH_MODELS,
                f'model must be one of {list(TRUTH_MODELS)}, got {self.model!r}',
            ),
            (
                self.truth_model is None or self.truth_model in TRUTH_MODELS,
                f'truth_model must be one of {list(TRUTH_MODELS)} or None, got '
                f'{self.truth_model!r}',
            ),
            (
                math.isfinite(self.depth) and self.depth > 0,
                f'depth must be a positive number of metres, got {self.depth}',
            ),
            (
                int(self.runs) == self.runs and self.runs >= 1,
                f'runs must be a whole number >= 1, got {self.runs}',
            ),
            (
                int(self.seed) == self.seed and self.seed >= 0,
                f'seed must be a whole number >= 0, got {self.seed}',
            ),
            (
                math.isfinite(self.uncertainty) and 0 <= self.uncertainty < 1,
                f'uncertainty must be in [0, 1) (a relative spread), got {self.uncertainty}',
            ),
            (
                math.isfinite(self.current) and 0 <= self.current <= 2,
                f'current must be a magnitude in [0, 2] m/s, got {self.current}',
            ),
            (
                self.noise in NOISE_LEVELS,
                f'noise must be one of {sorted(NOISE_LEVELS)}, got {self.noise!r}',
            ),
            (
                math.isfinite(self.latency) and 0 <= self.latency <= 10,
                f'latency must be in [0, 10] s, got {self.latency}',
            ),
            (
                len(self.guidance) >= 1
                and all(g in GUIDANCE for g in self.guidance)
                and len(set(self.guidance)) == len(self.guidance),
                f'guidance must be distinct names among {list(GUIDANCE)}, got '
                f'{list(self.guidance)}',
            ),
            (
                set(self.guidance_options) <= _GUIDANCE_OPTIONS,
                f'unknown guidance option(s): '
                f'{sorted(set(self.guidance_options) - _GUIDANCE_OPTIONS)}',
            ),
            (
                is_pitch_bound(self.max_pitch_deg),
                f'max_pitch_deg must be in [0, 90) deg (0: none) or None, got '
                f'{self.max_pitch_deg}',
            ),
            (
                self.tracker is None
                or self.tracker == 'tune'
                or (
                    isinstance(self.tracker, tuple)
                    and len(self.tracker) == 5
                    and all(math.isfinite(v) for v in self.tracker[1:4])
                ),
                f"tracker must be None, 'tune' or (mode, kp, ki, kd, reference_rate), got "
                f'{self.tracker}',
            ),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(message)
        for name in self.guidance:  # a bad option value is refused now, with its reason
            self.settings(name)

    def settings(self, name: str) -> GuidanceSettings:
        """Return guidance ``name``'s settings, with the options if it replans."""
        base = guidance_settings(name)
        return guidance_settings(name, **self.guidance_options) if base.replans else base


@dataclass(frozen=True)
class Draw:
    """One run's vehicle: ``factors`` {constant: factor}, ``current_down`` m/s, ``noise_seed``."""

    index: int
    factors: dict
    current_down: float
    noise_seed: int

    @property
    def truth_constants(self) -> tuple:
        """Return the draw as ``sim_node`` ``truth_constants`` entries (floats in repr form)."""
        return tuple(f'{name}*{factor!r}' for name, factor in self.factors.items())


def draw_runs(config: CampaignConfig, constants: Sequence[str]) -> list:
    """Return the campaign's draws from ``config.seed`` alone (``constants``: uncertain names)."""
    rng = np.random.default_rng(config.seed)
    u, c = config.uncertainty, config.current
    draws = []
    for index in range(config.runs):
        factors = (
            rng.uniform(1.0 - u, 1.0 + u, size=len(constants))
            if u > 0
            else np.ones(len(constants))
        )
        current = float(rng.uniform(-c, c)) if c > 0 else 0.0
        draws.append(
            Draw(
                index=index,
                factors=dict(zip(constants, (float(f) for f in factors))),
                current_down=current,
                noise_seed=int(rng.integers(0, 2**31 - 1)),
            )
        )
    return draws


def prepare_setups(config: CampaignConfig, seed: int = 0) -> tuple:
    """
    Build each guidance's mission setup and controller, once for every run.

    Returns ({guidance: :class:`MissionSetup`}, {guidance: its controller's report}).  A
    controller that is tuned (``config.tracker`` ``'tune'``, or a guidance's own tuned
    controller) is chosen and tuned once on the nominal plan from the nominal start, as the
    demo does (``--mode auto``).
    """
    base = MissionSetup(
        model=config.model,
        depth=config.depth,
        target_pitch_deg=config.target_pitch_deg,
        max_pitch_deg=config.max_pitch_deg,
        fin_time_constant=config.fin_time_constant,
        fin_rate_limit_deg_s=config.fin_rate_limit_deg_s,
        truth_model=config.truth_model,
    )
    nominal = truth_model(base)
    plan = solve_surfacing(planner_request(base, nominal.start))
    if not plan['success']:
        raise ValueError(
            f'no nominal plan for {config.model} from {config.depth:g} m: {plan["message"]}'
        )
    tuned = None
    setups, reports = {}, {}
    for name in config.guidance:
        if isinstance(config.tracker, tuple):
            mode, kp, ki, kd, rate = config.tracker
            controller, ise = (mode, kp, ki, kd, bool(rate)), None
        elif config.tracker == 'tune' or controller_preset(name).tuned:
            if tuned is None:
                model = truth_model(replace(base, truth_model=None))  # the planner's own
                tuned = _tune(model, plan, base.odom_rate, seed, truth_actuator(base))
            controller, ise = tuned
        else:
            own = controller_preset(name)
            controller, ise = (own.mode, own.kp, own.ki, own.kd, own.reference_rate), None
        mode, kp, ki, kd, rate = controller
        pitch_filter_tau = controller_preset(name).pitch_filter_tau
        tracker = TrackerSettings(
            mode=mode,
            kp=kp,
            ki=ki,
            kd=kd,
            reference_rate=rate,
            control_rate=base.odom_rate,
            pitch_filter_tau=pitch_filter_tau,
        )
        setups[name] = replace(base, guidance=config.settings(name), tracker=tracker)
        reports[name] = {
            'nominal_t_f': plan['t_f'],
            'mode': mode,
            'gains': {'kp': kp, 'ki': ki, 'kd': kd},
            'reference_rate': rate,
            'pitch_filter_tau': pitch_filter_tau,
            'ise': ise,
        }
    return setups, reports


def _tune(nominal, plan: dict, rate: float, seed: int, actuator) -> tuple:
    """Return ((mode, kp, ki, kd, reference_rate), ISE) tuned on the nominal ``plan``."""
    from ..control.pid import Reference
    from ..control.pid_tuning import choose_controller

    tuned = choose_controller(
        nominal,
        Reference.from_plan(plan),
        start=nominal.start,
        seed=seed,
        control_period=1.0 / rate,
        actuator=actuator,
    )
    g = tuned.gains
    return (tuned.mode, g['kp'], g['ki'], g['kd'], bool(tuned.reference_rate)), tuned.ise


def run_draw(setups: dict, config: CampaignConfig, draw: Draw) -> list:
    """Fly one draw: the rows of its truth optimum and one mission per guidance."""
    vehicle = {
        'truth_constants': draw.truth_constants,
        'current': (0.0, draw.current_down),
        'sensor': SensorModel(
            noise=NOISE_LEVELS[config.noise], latency=config.latency, seed=draw.noise_seed
        ),
    }
    first = replace(next(iter(setups.values())), **vehicle)
    truth = truth_model(first)
    optimum = vehicle_optimum(first, truth.start, PITCH_TOLERANCE_DEG)
    t_star = optimum['t_f'] if optimum['success'] else None
    rows = []
    for guidance in config.guidance:
        flown = fly_mission(replace(setups[guidance], **vehicle), learned=True)
        pitch_error = (
            None
            if flown['pitch_at_surface_deg'] is None
            else flown['pitch_at_surface_deg'] - config.target_pitch_deg
        )
        ratio = flown['surfacing_time'] / t_star if flown['surfaced'] and t_star else None
        success = bool(
            flown['surfaced']
            and ratio is not None
            and abs(pitch_error) <= PITCH_TOLERANCE_DEG
            and ratio <= TIME_TOLERANCE
        )
        rows.append(
            {
                'run': draw.index,
                'guidance': guidance,
                'success': success,
                'surfaced': flown['surfaced'],
                'status': flown['status'],
                'surfacing_time': flown['surfacing_time'],
                'pitch_at_surface_deg': flown['pitch_at_surface_deg'],
                'pitch_error_deg': pitch_error,
                't_f_star': t_star,
                't_f_star_pitch_deg': optimum['pitch_deg'] if t_star else None,
                'time_ratio': ratio,
                'planned_t_f': flown['planned_t_f'] if flown['planned'] else None,
                'final_planned_t_f': flown['final_planned_t_f'],
                'learned_t_f': flown['learned_t_f'],
                'learned_error': (
                    flown['learned_t_f'] / t_star - 1.0
                    if flown['learned_t_f'] and t_star
                    else None
                ),
                'plan_message': flown['plan_message'] if not flown['planned'] else '',
                'truth_optimum_message': '' if optimum['success'] else optimum['message'],
                'max_depth_excursion': flown['max_depth_excursion'],
                'max_depth': flown['max_depth'],
                'replans': flown['replans'],
                'replan_failures': flown['replan_failures'],
                'fin_travel_deg': flown['fin_travel_deg'],
                'current_down': draw.current_down,
                'noise_seed': draw.noise_seed,
                'truth_constants': list(draw.truth_constants),
                'factors': dict(draw.factors),
            }
        )
    return rows


def _run_task(args):
    return run_draw(*args)


def run_campaign(
    config: CampaignConfig,
    *,
    workers: Optional[int] = None,
    scheduler: Optional[str] = None,
    progress: Optional[Callable[[int, int], None]] = None,
    setups: Optional[dict] = None,
    tuning_seed: int = 0,
) -> dict:
    """
    Run a campaign.

    Returns the summary of :func:`summarize` plus ``rows``, ``controllers`` (each guidance's
    controller report), ``config``, ``wall_time``.

    ``workers``: size of the local process pool (default: all cores; 1 runs in this process);
    ``scheduler``: a Dask distributed scheduler address (``tcp://host:port``) instead of the pool.
    ``progress(done, total)`` is called as draws complete.  ``setups`` ({guidance:
    :class:`MissionSetup`}, from :func:`prepare_setups`) skips the controller tuning.
    """
    from ..vehicle.models import make_model

    started = time.perf_counter()
    controllers = None
    if setups is None:
        setups, controllers = prepare_setups(config, seed=tuning_seed)
    family = config.truth_model or config.model
    draws = draw_runs(config, make_model(family).uncertain_constants())
    tasks = [(setups, config, draw) for draw in draws]
    rows = []

    def collect(result):
        rows.extend(result)
        if progress is not None:
            progress(len(rows) // len(config.guidance), len(tasks))

    if scheduler:
        from dask.distributed import as_completed as dask_completed
        from dask.distributed import Client

        with Client(scheduler) as client:
            futures = client.map(_run_task, tasks, pure=False)
            for future in dask_completed(futures):
                collect(future.result())
    elif (workers or os.cpu_count() or 1) <= 1:
        for task in tasks:
            collect(_run_task(task))
    else:
        context = multiprocessing.get_context('spawn')
        with ProcessPoolExecutor(
            max_workers=workers or os.cpu_count(), mp_context=context
        ) as pool:
            for future in as_completed([pool.submit(_run_task, task) for task in tasks]):
                collect(future.result())
    rows.sort(key=lambda r: (r['run'], config.guidance.index(r['guidance'])))
    summary = summarize(rows, config.guidance)
    summary.update(
        config={
            'model': config.model,
            'truth_model': config.truth_model,
            'depth': config.depth,
            'runs': config.runs,
            'seed': config.seed,
            'uncertainty': config.uncertainty,
            'current': config.current,
            'noise': config.noise,
            'latency': config.latency,
            'guidance': list(config.guidance),
            'guidance_options': dict(config.guidance_options),
            'guidance_settings': {name: asdict(setups[name].guidance) for name in config.guidance},
            'max_pitch_deg': max_pitch_for(config.model, config.max_pitch_deg) or 0.0,
            'fin_actuator': asdict(truth_actuator(next(iter(setups.values())))),
        },
        controllers=controllers,
        wall_time=time.perf_counter() - started,
        rows=rows,
    )
    return summary


def _stats(values) -> dict:
    values = np.asarray([v for v in values if v is not None], dtype=float)
    if values.size == 0:
        return {'median': None, 'p95': None, 'max': None, 'n': 0}
    return {
        'median': float(np.median(values)),
        'p95': float(np.percentile(values, 95)),
        'max': float(np.max(values)),
        'n': int(values.size),
    }


def summarize(rows, guidance: Sequence[str]) -> dict:
    """
    Summarize a campaign's rows per guidance.

    Per guidance: ``runs``, ``success_rate``, ``surfaced_rate``, ``truth_feasible_rate`` (draws
    whose own optimum exists: a drawn vehicle may be unable to surface within
    ``PITCH_TOLERANCE_DEG`` of the target pitch with its fin), ``success_rate_feasible``
    (success among those), ``pitch_error_deg`` (|error|) and ``time_ratio`` {median, p95, max,
    n} over the runs that surfaced, ``fin_travel_deg`` and ``replan_failures`` over every run,
    ``learned_error`` (|learned t_f / t_f* - 1|) where the guidance learns.  The first guidance's
    figures are also at the top level.
    """
    by = {}
    for name in guidance:
        mine = [r for r in rows if r['guidance'] == name]
        n = len(mine)
        feasible = [r for r in mine if r['t_f_star'] is not None]
        by[name] = {
            'runs': n,
            'success_rate': sum(r['success'] for r in mine) / n if n else None,
            'truth_feasible_rate': len(feasible) / n if n else None,
            'success_rate_feasible': (
                sum(r['success'] for r in feasible) / len(feasible) if feasible else None
            ),
            'surfaced_rate': sum(r['surfaced'] for r in mine) / n if n else None,
            'pitch_error_deg': _stats(
                abs(r['pitch_error_deg']) if r['pitch_error_deg'] is not None else None
                for r in mine
            ),
            'time_ratio': _stats(r['time_ratio'] for r in mine),
            'fin_travel_deg': _stats(r.get('fin_travel_deg') for r in mine),
            'replan_failures': _stats(r.get('replan_failures') for r in mine),
            'learned_error': _stats(
                abs(r['learned_error']) if r.get('learned_error') is not None else None
                for r in mine
            ),
        }
    return dict(by[guidance[0]], by_guidance=by)
