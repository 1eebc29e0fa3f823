"""
One surfacing mission flown offline: the loop the three nodes close over topics, as a for-loop.

The pieces are the ones the nodes host: :class:`~auv_bangbang.vehicle.TruthSimulator`
(``sim_node``: the truth model, the sensors), :func:`~auv_bangbang.planning.solve_surfacing`
on the planner's model (``planner_node``), :class:`~auv_bangbang.tracking.PitchTracker`
(``pid_node``).  They are
stepped the way ``sim_node`` in lockstep and ``pid_node`` with ``control_on_odometry`` step them:
at every odometry instant the controller answers the newest measurement, and the simulator
integrates the next period with that fin.  The plan is asked for from the first odometry (the
live state, as measured), stamped with its instant.

Guidance ``open_loop`` is the paper's scheme: plan once, track the planned pitch with the PID.
Guidance ``replan`` replans every ``replan_period`` s from the measured state on the planner's
model (:func:`~auv_bangbang.replanning.replan_surfacing`, warm-started from the plan in force,
the planner's global search as fallback), not in the last ``replan_freeze`` s of the plan; a
replan that fails keeps the plan in force.  Guidance ``replan_observer`` replans the same way on
the planner's model plus the disturbance accelerations a
:class:`~auv_bangbang.estimation.DisturbanceEstimator` sees in the last ``observer_window`` s
of odometry, each paired by stamp with the fin held up to it (the fin feedback ``sim_node``
publishes on ``auv/joint_states``).  Guidance ``replan_estimator`` replans on the model with
its uncertain constants estimated (:class:`~auv_bangbang.estimation.ConstantsEstimator`, the last
``estimator_window`` s).  Guidance ``replan_kalman`` replans from the state a
:class:`~auv_bangbang.estimation.StateFilter` estimates from the same odometry and fins, on the
model plus the disturbance accelerations that filter estimates with it (a random walk of
``disturbance_walk``).  With ``state_filter`` the other replanning guidances also start their
replans from such a filter's state (run on the model each replan plans on) instead of the
latest noisy sample.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Optional

import numpy as np

from .auv_models import is_pitch_bound, make_model, max_pitch_for
from .estimation import (
    ConstantsEstimator,
    DisturbanceEstimator,
    estimates_constants,
    StateFilter,
)
from .planning import (
    PLANNER_SEARCH,
    ReplanRequest,
    request_model,
    solve_replan,
    solve_surfacing,
    SurfacingRequest,
    with_estimate,
    with_filter_estimate,
)
from .receding_horizon import fallback_options, final_arc_margin_deg, RecedingHorizon
from .tracking import PitchTracker, TrackerSettings
from .vehicle import SensorModel, TruthSimulator


__all__ = ['GUIDANCE', 'MissionSetup', 'fly_mission', 'truth_model', 'planner_request']

GUIDANCE = ('open_loop', 'replan', 'replan_observer', 'replan_estimator', 'replan_kalman')


@dataclass(frozen=True)
class MissionSetup:
    """
    Everything one mission needs (plain data, picklable).  SI units, radians, degrees where named.

    ``model_constants`` apply to the planner's model and the vehicle alike (``model_constants``
    of the nodes' shared block); ``truth_constants`` and ``current`` (north, down m/s) to the
    vehicle only (``sim_node``); ``sensor`` is the odometry (``odom_noise``, ``noise_seed``,
    ``odom_latency``); ``tracker`` the ``pid_node`` parameters; ``planner_options`` the
    planner's solver options; ``plan_fin_margin_deg`` the fin authority the planner leaves to
    the PID (it plans with ``fin_limit_deg`` less the margin); ``final_arc_margin_deg`` the
    same on the last arc only, in replans (guidance ``replan``; None: the model's default,
    :data:`~auv_bangbang.receding_horizon.FINAL_ARC_MARGIN_DEG`); ``max_time_factor``: the mission
    ends unsurfaced after that many planned durations (plus 10 s); ``max_pitch_deg`` the plans'
    pitch bound (deg; None: the model's default, 30 on remus100; 0: none;
    :func:`~auv_bangbang.auv_models.max_pitch_for`);
    ``replan_pitch_relax_deg``: how far a replan may move its aim when the target pitch is out of
    reach (:func:`~auv_bangbang.replanning.replan_surfacing`, 0: never); ``state_filter``:
    replans start from the filtered odometry (always with ``replan_kalman``);
    ``disturbance_walk`` (m/s^2, m/s^2, rad/s^2 per square-root second): how fast
    ``replan_kalman``'s disturbance may change; ``current_walk`` (m/s per square-root second):
    the same for the water current it estimates (replans plan in it; 0: none estimated);
    ``attribute_disturbance``: ``replan_kalman``'s replans explain the estimated disturbance by
    changes of the uncertain constants (:func:`~auv_bangbang.planning.attribute_disturbance`)
    instead of planning it as a constant acceleration; ``estimate_constants``: ``replan_kalman``'s
    filter estimates the uncertain constants as states instead (None: the model's default,
    :data:`~auv_bangbang.estimation.ESTIMATE_CONSTANTS`).
    """

    model: str = 'paper'
    depth: float = 50.0
    target_pitch_deg: float = 10.0
    fin_limit_deg: float = 7.0
    model_constants: tuple = ()
    truth_constants: tuple = ()
    current: tuple = (0.0, 0.0)
    sensor: SensorModel = field(default_factory=SensorModel)
    tracker: TrackerSettings = field(default_factory=TrackerSettings)
    guidance: str = 'open_loop'
    odom_rate: float = 20.0
    integration_step: float = 0.005
    planner_options: dict = field(default_factory=lambda: dict(PLANNER_SEARCH))
    planner_seed: int = 0
    path_spacing: float = 0.1
    max_time_factor: float = 2.0
    replan_period: float = 2.0
    replan_freeze: float = 3.0
    plan_fin_margin_deg: float = 0.0
    final_arc_margin_deg: Optional[float] = None  # None: the model's default
    replan_pitch_relax_deg: float = 0.0  # deg a replan's aim may move when 10 deg is out of reach
    observer_window: float = 3.0
    estimator_window: float = 30.0
    max_pitch_deg: Optional[float] = None  # deg, |pitch| bound of the plans; 0: none
    state_filter: bool = False
    disturbance_walk: float = 0.01
    current_walk: float = 1e-2
    attribute_disturbance: bool = True
    estimate_constants: Optional[bool] = None  # None: the model's default

    def __post_init__(self):
        if self.guidance not in GUIDANCE:
            raise ValueError(f'guidance must be one of {GUIDANCE}, got {self.guidance!r}')
        if not (math.isfinite(self.depth) and self.depth > 0):
            raise ValueError(f'depth must be a positive number of metres, got {self.depth}')
        if not is_pitch_bound(self.max_pitch_deg):
            raise ValueError(
                'max_pitch_deg must be in [0, 90) deg (0: none) or None (the model default), '
                f'got {self.max_pitch_deg}'
            )
        if not (0.0 <= self.plan_fin_margin_deg < self.fin_limit_deg):
            raise ValueError(
                'plan_fin_margin_deg must be in [0, fin_limit_deg), '
                f'got {self.plan_fin_margin_deg}'
            )
        if not (final_arc_margin_deg(self.model, self.final_arc_margin_deg) < self.fin_limit_deg):
            raise ValueError(
                'final_arc_margin_deg must be in [0, fin_limit_deg), '
                f'got {self.final_arc_margin_deg}'
            )
        if not (
            math.isfinite(self.replan_pitch_relax_deg) and 0 <= self.replan_pitch_relax_deg <= 30
        ):
            raise ValueError(
                f'replan_pitch_relax_deg must be in [0, 30] deg, got {self.replan_pitch_relax_deg}'
            )
        if not (math.isfinite(self.disturbance_walk) and self.disturbance_walk > 0):
            raise ValueError(f'disturbance_walk must be > 0, got {self.disturbance_walk}')
        if not (math.isfinite(self.current_walk) and self.current_walk >= 0):
            raise ValueError(f'current_walk must be >= 0, got {self.current_walk}')
        estimates_constants(self.model, self.estimate_constants)  # a bad value is refused now
        if not (math.isfinite(self.odom_rate) and self.odom_rate > 0):
            raise ValueError(f'odom_rate must be > 0 Hz, got {self.odom_rate}')


def _nominal(setup: MissionSetup):
    model = make_model(setup.model, fin_limit=math.radians(setup.fin_limit_deg))
    model = model.with_constants(setup.model_constants)
    start = model.start.copy()
    start[5] = setup.depth
    return replace(model, start=start)


def truth_model(setup: MissionSetup):
    """Return the vehicle as simulated: the planner's model, ``truth_constants``, ``current``."""
    model = _nominal(setup).with_constants(setup.truth_constants)
    return model.with_current(*setup.current) if any(setup.current) else model


def planner_request(setup: MissionSetup, start, truth: bool = False) -> SurfacingRequest:
    """
    Build the planner's request from a start state.

    ``start`` is [u, w, q, theta, x, z].  With ``truth`` the request plans on the vehicle's
    own model (its constants and the current): the truth optimum, checked
    to 1e-4 (m, rad; a drawn vehicle's optimum need not verify to the planner's 1e-6).
    """
    constants = tuple(setup.model_constants) + (tuple(setup.truth_constants) if truth else ())
    return SurfacingRequest(
        model=setup.model,
        constants=constants,
        fin_limit=math.radians(
            setup.fin_limit_deg - (0.0 if truth else setup.plan_fin_margin_deg)
        ),
        start=tuple(float(v) for v in start),
        pitch_deg=setup.target_pitch_deg,
        options=dict(setup.planner_options),
        seed=setup.planner_seed,
        spacing=setup.path_spacing,
        current=tuple(setup.current) if truth else (0.0, 0.0),
        tolerance=1e-4 if truth else None,
        max_pitch_deg=max_pitch_for(setup.model, setup.max_pitch_deg),
    )


def fly_mission(setup: MissionSetup, record: bool = False) -> dict:
    """
    Fly one mission offline.

    Returns plain data (SI, degrees where the key says so): ``planned`` (a first plan was
    found), ``plan_message``, ``planned_t_f`` (s, the first plan), ``final_planned_t_f`` (s from
    the first plan's stamp to the end of the last plan in force), ``replans`` and
    ``replan_failures`` (guidance ``replan``), ``surfaced``,
    ``status`` (surfaced, diverged, timeout, no plan), ``surfacing_time`` (s from the plan's
    stamp), ``pitch_at_surface_deg``, ``max_depth_excursion`` (m: the largest |depth - planned
    depth| before surfacing, the plan held at its end depth after t_f), ``max_depth`` (m), and
    with ``record`` the arrays ``times``, ``states`` (true), ``measured``, ``fins``.
    """
    truth = truth_model(setup)
    sim = TruthSimulator(truth, setup.integration_step, setup.sensor)
    tracker = PitchTracker(setup.tracker)
    first = sim.measure()
    plan = solve_surfacing(planner_request(setup, first.state))
    out = {
        'planned': bool(plan['success']),
        'plan_message': plan['message'],
        'planned_t_f': plan['t_f'],
        'plan_wall_time': plan.get('wall_time'),
        'surfaced': False,
        'status': 'no plan',
        'surfacing_time': None,
        'pitch_at_surface_deg': None,
        'max_depth_excursion': None,
        'max_depth': float(sim.state[5]),
        'final_planned_t_f': None,
        'replans': 0,
        'replan_failures': 0,
    }
    if not plan['success']:
        return out
    first_stamp = stamp = first.stamp
    plan_t_f = plan['t_f']
    plan_times = np.asarray(plan['times'])
    plan_depth = np.asarray(plan['states'])[:, 5]
    tracker.set_schedule(stamp, plan['fin_times'], plan['fins'])
    tracker.set_plan(stamp, plan_times, np.asarray(plan['states'])[:, 3])
    period = 1.0 / setup.odom_rate
    n_max = int(math.ceil((setup.max_time_factor * plan['t_f'] + 10.0) / period))
    excursion, deepest = 0.0, float(sim.state[5])
    replanning = setup.guidance.startswith('replan')
    horizon = RecedingHorizon(setup.replan_period if replanning else 0.0, setup.replan_freeze)
    observer = None
    if setup.guidance == 'replan_observer':
        observer = DisturbanceEstimator(_nominal(setup), setup.observer_window)
    elif setup.guidance == 'replan_estimator':
        observer = ConstantsEstimator(_nominal(setup), setup.estimator_window)
    state_filter = None
    if setup.guidance == 'replan_kalman':
        state_filter = StateFilter.offset_free(
            _nominal(setup),
            setup.sensor.state_noise(),
            setup.disturbance_walk,
            setup.current_walk,
            estimates_constants(setup.model, setup.estimate_constants),
        )
    elif replanning and setup.state_filter:
        state_filter = StateFilter(_nominal(setup), noise=setup.sensor.state_noise())
    horizon.adopt(stamp, plan['arcs'], plan['controls'], plan['t_f'])
    replans = failures = 0
    rows = []
    for k in range(n_max + 1):
        y = sim.measure()
        if state_filter is not None:
            state_filter.measured(y.stamp, y.state)
        start = y.state if state_filter is None else state_filter.state_at(y.stamp)
        start = y.state if start is None else start
        if horizon.due(y.stamp, start[5]):  # (a filtered state at the surface: no replan)
            horizon.attempted(y.stamp)
            replans += 1
            _, arcs, controls, _ = horizon.plan
            request = planner_request(setup, start)
            request = replace(
                request, options=fallback_options(request.options, setup.replan_period)
            )
            if observer is not None:
                request = with_estimate(request, observer.estimate())
            if state_filter is not None and state_filter.n_disturbance:
                request = with_filter_estimate(request, state_filter, setup.attribute_disturbance)
            elif state_filter is not None:  # filter on from now with what the replan assumes
                state_filter.set_model(request_model(request))
            new = solve_replan(
                ReplanRequest(
                    request,
                    tuple(arcs),
                    tuple(controls),
                    horizon.elapsed(y.stamp),
                    math.radians(final_arc_margin_deg(setup.model, setup.final_arc_margin_deg)),
                    setup.replan_pitch_relax_deg,
                )
            )
            if new['success']:
                stamp, plan_t_f = y.stamp, new['t_f']
                horizon.adopt(stamp, new['arcs'], new['controls'], plan_t_f)
                plan_times = np.asarray(new['times'])
                states = np.asarray(new['states'])
                plan_depth = states[:, 5]
                tracker.set_schedule(stamp, new['fin_times'], new['fins'])
                tracker.set_plan(stamp, plan_times, states[:, 3])
            else:
                failures += 1
        tracker.measured(y.stamp, y.state[3], y.state[5])
        if observer is not None:  # paired by stamp with the fin feedback, as on a node
            observer.measured(y.stamp, y.state)
        if tracker.wants_command():
            sim.set_fin(tracker.control(y.stamp))
        if record:
            rows.append((sim.t, *sim.state, *y.state, sim.fin))
        if sim.status != 'running' or k == n_max:
            break
        sim.advance((k + 1) * period)
        for estimator in (observer, state_filter):  # the fin held over the step (joint_states)
            if estimator is not None:
                estimator.fin_applied(sim.t, sim.fin)
        if sim.status != 'surfaced':
            planned = float(np.interp(sim.t - stamp, plan_times, plan_depth))
            excursion = max(excursion, abs(float(sim.state[5]) - planned))
        deepest = max(deepest, float(sim.state[5]))
    out.update(
        status=sim.status if sim.status != 'running' else 'timeout',
        surfaced=sim.status == 'surfaced',
        max_depth_excursion=excursion,
        max_depth=deepest,
        final_planned_t_f=stamp + plan_t_f - first_stamp,
        replans=replans,
        replan_failures=failures,
    )
    if sim.status == 'surfaced':
        out.update(
            surfacing_time=sim.event_time - first_stamp,
            pitch_at_surface_deg=math.degrees(sim.state[3]),
        )
    if record:
        data = np.array(rows)
        out.update(times=data[:, 0], states=data[:, 1:7], measured=data[:, 7:13], fins=data[:, 13])
    return out
