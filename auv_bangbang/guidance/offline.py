"""
One surfacing mission flown offline: the loop the three nodes close over topics, as a for-loop.

The pieces are the ones the nodes host: :class:`~auv_bangbang.vehicle.truth.TruthSimulator`
(``sim_node``: the truth model, the sensors), a :class:`~auv_bangbang.guidance.guidance.Guidance`
with :func:`~auv_bangbang.guidance.planning.solve_surfacing` and
:func:`~auv_bangbang.guidance.planning.solve_replan` on the planner's model (``planner_node``),
:class:`~auv_bangbang.control.tracking.PitchTracker` (``pid_node``).  They are stepped the way
``sim_node`` in lockstep and ``pid_node`` with ``control_on_odometry`` step them: at every odometry
instant the guidance takes the newest measurement (and replans when due), the controller answers
it, and the simulator integrates the next period with that fin, whose value the guidance then takes
as fin feedback.  The plan is asked for from the first odometry (the live state, as measured),
stamped with its instant. A replan is solved at once, in mission time; its answer is adopted at
once too, or, with ``replan_latency``, at the first odometry instant that much later (a node's
solve latency in mission time), the plan in force flown meanwhile.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
import math
from typing import Optional

import numpy as np

from .guidance import Guidance
from .monitor import MissionMonitor
from .planning import PLANNER_SEARCH, solve_replan, solve_surfacing, SurfacingRequest
from .presets import (
    controller_preset,
    DEFAULT_GUIDANCE,
    final_arc_margin_deg,
    guidance_settings,
    GuidanceSettings,
)
from ..control.tracking import PitchTracker, TrackerSettings
from ..vehicle.actuator import fin_actuator, FinActuator
from ..vehicle.models import make_model, TRUTH_MODELS
from ..vehicle.surfacing import is_pitch_bound, max_pitch_for
from ..vehicle.truth import SensorModel, TruthSimulator


__all__ = [
    'MissionSetup',
    'truth_family',
    'fly_mission',
    'truth_model',
    'truth_actuator',
    'planner_request',
    'vehicle_optimum',
    'preset_tracker',
]


def preset_tracker(name: str, control_rate: float = 20.0) -> TrackerSettings:
    """Return the ``pid_node`` settings of guidance ``name``'s controller (its fixed gains)."""
    return TrackerSettings(**controller_preset(name).parameters(), control_rate=control_rate)


@dataclass(frozen=True)
class MissionSetup:
    """
    Everything one mission needs (plain data, picklable).  SI units, radians, degrees where named.

    ``model_constants`` apply to the planner's model and the vehicle alike (``model_constants``
    of the nodes' shared block); ``truth_model`` (None: ``model``) is the vehicle's model family
    (``sim_node`` ``truth_model``; another family starts at its own cruise speed and takes
    neither ``model_constants`` nor the planner's defaults); ``truth_constants`` and ``current``
    (north, down m/s) apply to the vehicle only (``sim_node``); ``sensor`` is the odometry
    (``odom_noise``, ``noise_seed``, ``odom_latency``); ``tracker`` the ``pid_node``
    parameters; ``guidance`` the planner's
    (:class:`~auv_bangbang.guidance.presets.GuidanceSettings`; default ``closed_loop`` with its
    controller: :meth:`preset`); ``planner_options`` the planner's solver options;
    ``plan_fin_margin_deg`` the fin authority the planner leaves to the PID (it plans with
    ``fin_limit_deg`` less the margin); ``max_time_factor``: the mission ends unsurfaced after
    that many planned durations of the plan in force, never fewer than of the first plan (plus
    10 s; :class:`~auv_bangbang.guidance.monitor.MissionMonitor`); ``max_pitch_deg`` the
    plans' pitch bound (deg; None: the model's default, 30 on remus100; 0: none;
    :func:`~auv_bangbang.vehicle.surfacing.max_pitch_for`); ``replan_latency`` (s of mission
    time): a replan's answer is adopted that long after its odometry (0: at once), as
    ``planner_node``'s arrive one solve later.
    """

    model: str = 'paper'
    depth: float = 50.0
    target_pitch_deg: float = 10.0
    fin_limit_deg: float = 7.0
    model_constants: tuple = ()
    truth_constants: tuple = ()
    current: tuple = (0.0, 0.0)
    sensor: SensorModel = field(default_factory=SensorModel)
    tracker: TrackerSettings = field(default_factory=lambda: preset_tracker(DEFAULT_GUIDANCE))
    guidance: GuidanceSettings = field(default_factory=lambda: guidance_settings(DEFAULT_GUIDANCE))
    odom_rate: float = 20.0
    integration_step: float = 0.005
    planner_options: dict = field(default_factory=lambda: dict(PLANNER_SEARCH))
    planner_seed: int = 0
    path_spacing: float = 0.1
    max_time_factor: float = 2.0
    plan_fin_margin_deg: float = 0.0
    max_pitch_deg: Optional[float] = None  # deg, |pitch| bound of the plans; 0: none
    fin_time_constant: Optional[float] = None  # s; None: the model's
    fin_rate_limit_deg_s: Optional[float] = None  # deg/s; None: the model's; 0: none
    truth_model: Optional[str] = None  # the vehicle's model family; None: the planner's
    replan_latency: float = 0.0  # s of mission time from a replan's odometry to its adoption

    def __post_init__(self):
        if not isinstance(self.guidance, GuidanceSettings):
            raise ValueError(
                f'guidance must be GuidanceSettings (presets.guidance_settings), got '
                f'{self.guidance!r}'
            )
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
        margin = final_arc_margin_deg(self.model, self.guidance.final_arc_margin_deg)
        if not margin < self.fin_limit_deg:
            raise ValueError(f'final_arc_margin_deg must be in [0, fin_limit_deg), got {margin}')
        if not (math.isfinite(self.replan_latency) and 0 <= self.replan_latency <= 10):
            raise ValueError(f'replan_latency must be in [0, 10] s, got {self.replan_latency}')
        if not (math.isfinite(self.odom_rate) and self.odom_rate > 0):
            raise ValueError(f'odom_rate must be > 0 Hz, got {self.odom_rate}')
        if self.truth_model is not None and self.truth_model not in TRUTH_MODELS:
            raise ValueError(
                f'truth_model must be one of {list(TRUTH_MODELS)} or None, '
                f'got {self.truth_model!r}'
            )
        truth_actuator(self)  # a bad servo is refused now

    @classmethod
    def preset(cls, name: str, **fields) -> 'MissionSetup':
        """
        Return the setup of guidance ``name`` (:data:`~auv_bangbang.guidance.presets.GUIDANCE`).

        The guidance's settings and its controller's fixed gains, at the odometry rate;
        ``fields`` set the rest (and may override either).
        """
        rate = fields.get('odom_rate', 20.0)
        return cls(
            **{
                'guidance': guidance_settings(name),
                'tracker': preset_tracker(name, control_rate=rate),
                **fields,
            }
        )


def _nominal(setup: MissionSetup, family: Optional[str] = None):
    """Return ``family``'s model (default the planner's) at the setup's depth and fin limit."""
    name = setup.model if family is None else family
    model = make_model(name, fin_limit=math.radians(setup.fin_limit_deg))
    if name == setup.model:
        model = model.with_constants(setup.model_constants)
    start = model.start.copy()
    start[5] = setup.depth
    return replace(model, start=start)


def truth_family(setup: MissionSetup) -> str:
    """Return the vehicle's model family: ``truth_model``, or the planner's model."""
    return setup.model if setup.truth_model is None else setup.truth_model


def truth_model(setup: MissionSetup):
    """Return the vehicle as simulated: its family's model, ``truth_constants``, ``current``."""
    model = _nominal(setup, truth_family(setup)).with_constants(setup.truth_constants)
    return model.with_current(*setup.current) if any(setup.current) else model


def truth_actuator(setup: MissionSetup) -> FinActuator:
    """Return the vehicle's fin servo: its family's, with the setup's values where given."""
    rate = setup.fin_rate_limit_deg_s
    return fin_actuator(
        truth_family(setup), setup.fin_time_constant, None if rate is None else math.radians(rate)
    )


def planner_request(setup: MissionSetup, start, truth: bool = False) -> SurfacingRequest:
    """
    Build the planner's request from a start state.

    ``start`` is [u, w, q, theta, x, z].  With ``truth`` the request plans on the vehicle's
    own model (its family, its constants and the current): the truth optimum, checked
    to 1e-4 (m, rad; a drawn vehicle's optimum need not verify to the planner's 1e-6).
    """
    family = truth_family(setup) if truth else setup.model
    constants = (tuple(setup.model_constants) if family == setup.model else ()) + (
        tuple(setup.truth_constants) if truth else ()
    )
    return SurfacingRequest(
        model=family,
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
        max_pitch_deg=max_pitch_for(family, setup.max_pitch_deg),
    )


#: Bisections of :func:`vehicle_optimum` towards the target pitch (2 deg in 2^-5: 0.06 deg).
NEAREST_PITCH_BISECTIONS = 5


def vehicle_optimum(setup: MissionSetup, start, band_deg: float = 0.0) -> dict:
    """
    Return the vehicle's own optimum from ``start``: the answer of :func:`solve_surfacing`.

    Planned on the vehicle (:func:`planner_request` with ``truth``).  Where the target pitch is
    out of the vehicle's reach and ``band_deg`` > 0, the fastest surfacing at the reachable
    pitch nearest the target within ``band_deg`` of it (each side's edge tried, then
    :data:`NEAREST_PITCH_BISECTIONS` bisections towards the target; the nearer side kept).
    ``pitch_deg`` is the pitch planned; without success the answer at the target.
    """
    request = planner_request(setup, start, truth=True)
    plan = solve_surfacing(request)
    plan['pitch_deg'] = request.pitch_deg
    if plan['success'] or not band_deg > 0:
        return plan
    best, offset_best = None, math.inf
    for sign in (1.0, -1.0):
        inside, outside = 0.0, float(band_deg)  # offsets: out of reach, reachable
        found = solve_surfacing(replace(request, pitch_deg=request.pitch_deg + sign * outside))
        if not found['success']:
            continue
        for _ in range(NEAREST_PITCH_BISECTIONS):
            middle = 0.5 * (inside + outside)
            closer = solve_surfacing(replace(request, pitch_deg=request.pitch_deg + sign * middle))
            if closer['success']:
                found, outside = closer, middle
            else:
                inside = middle
        if outside < offset_best:
            best, offset_best = found, outside
            best['pitch_deg'] = request.pitch_deg + sign * outside
    return plan if best is None else best


def fly_mission(setup: MissionSetup, record: bool = False, learned: bool = False) -> dict:
    """
    Fly one mission offline.

    Returns plain data (SI, degrees where the key says so): ``planned`` (a first plan was
    found), ``plan_message``, ``planned_t_f`` (s, the first plan), ``final_planned_t_f`` (s from
    the first plan's stamp to the end of the last plan in force), ``replans`` and
    ``replan_failures``, ``fin_travel_deg`` (the fin's total travel, its sum of |change| at
    the odometry instants), ``surfaced``, ``status`` (surfaced, diverged, timeout, no plan),
    ``surfacing_time`` (s from the plan's stamp), ``pitch_at_surface_deg``,
    ``max_depth_excursion`` (m: the largest |depth - planned depth| before surfacing, the plan
    held at its end depth after t_f), ``max_depth`` (m), and with ``record`` the arrays
    ``times``, ``states`` (true), ``measured``, ``fins`` (actual) and ``fin_commands``.  With
    ``learned``, ``learned_t_f`` (s): the optimum from the mission's start on the model as the
    guidance learned it by the end (its constants, disturbance and current; None where it
    learns nothing or finds no plan), which the vehicle's own optimum tells how far the learned
    model is from the truth where it counts.
    """
    truth = truth_model(setup)
    sim = TruthSimulator(
        truth, setup.integration_step, setup.sensor, actuator=truth_actuator(setup)
    )
    tracker = PitchTracker(setup.tracker)
    guidance = Guidance.for_model(setup.guidance, _nominal(setup), setup.sensor.state_noise())
    first = sim.measure()
    request = planner_request(setup, first.state)
    plan = solve_surfacing(request)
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
        'fin_travel_deg': 0.0,
        'learned_t_f': None,
    }
    if not plan['success']:
        return out
    guidance.start(first.stamp, request, plan)
    stamp, plan_times, plan_depth = _follow(tracker, first.stamp, plan)
    period = 1.0 / setup.odom_rate
    # the give-up time follows the plan in force (as the Surface action's)
    monitor = MissionMonitor(
        first.stamp,
        first.stamp + plan['t_f'],
        setup.target_pitch_deg,
        give_up_factor=setup.max_time_factor,
    )
    excursion, deepest = 0.0, float(sim.state[5])
    travel, last_fin = 0.0, sim.fin
    rows = []
    k = 0
    pending = None  # (odometry stamp, answer) of a replan not yet adopted
    while True:
        y = sim.measure()
        guidance.measured(y.stamp, y.state)
        if pending is None and guidance.due(y.stamp, y.state):
            pending = (y.stamp, solve_replan(guidance.replan(y.stamp, y.state).request))
        if pending is not None and y.stamp >= pending[0] + setup.replan_latency - 1e-9:
            asked, new = pending
            pending = None
            if guidance.adopt(asked, new, y.stamp):
                stamp, plan_times, plan_depth = _follow(tracker, asked, new)
                monitor.plan_in_force(guidance.planned_surfacing)
        tracker.measured(y.stamp, y.state[3], y.state[5], y.state[2])
        if tracker.wants_command():
            sim.set_fin(tracker.control(y.stamp))
        if record:
            rows.append((sim.t, *sim.state, *y.state, sim.fin, sim.fin_command))
        if sim.status != 'running' or k * period >= monitor.give_up - first.stamp - 1e-9:
            break
        k += 1
        sim.advance(k * period)
        guidance.fin_applied(sim.t, sim.fin)  # the fin at the step's end (joint_states)
        travel += abs(sim.fin - last_fin)
        last_fin = sim.fin
        if sim.status != 'surfaced':
            planned = float(np.interp(sim.t - stamp, plan_times, plan_depth))
            excursion = max(excursion, abs(float(sim.state[5]) - planned))
        deepest = max(deepest, float(sim.state[5]))
    out.update(
        status=sim.status if sim.status != 'running' else 'timeout',
        surfaced=sim.status == 'surfaced',
        max_depth_excursion=excursion,
        max_depth=deepest,
        final_planned_t_f=guidance.planned_surfacing - first.stamp,
        replans=guidance.replans,
        replan_failures=guidance.failures,
        fin_travel_deg=math.degrees(travel),
    )
    if learned:
        model = guidance.learned_request(request)
        if model is not None:
            again = solve_surfacing(model)
            out['learned_t_f'] = float(again['t_f']) if again['success'] else None
    if sim.status == 'surfaced':
        out.update(
            surfacing_time=sim.event_time - first.stamp,
            pitch_at_surface_deg=math.degrees(sim.state[3]),
        )
    if record:
        data = np.array(rows)
        out.update(
            times=data[:, 0],
            states=data[:, 1:7],
            measured=data[:, 7:13],
            fins=data[:, 13],
            fin_commands=data[:, 14],
        )
    return out


def _follow(tracker: PitchTracker, stamp: float, plan: dict) -> tuple:
    """Give ``tracker`` the plan from ``stamp``; return (stamp, plan times s, plan depths m)."""
    times = np.asarray(plan['times'])
    states = np.asarray(plan['states'])
    tracker.set_schedule(stamp, plan['fin_times'], plan['fins'])
    tracker.set_plan(stamp, times, states[:, 3])
    return stamp, times, states[:, 5]
