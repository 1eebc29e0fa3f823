"""
Named guidances: what a mission flies, as plain data (no ROS, no numba: every node reads it).

A guidance is a :class:`GuidanceSettings` (when to replan, from which estimate, with which
margins) and the controller it was measured with (:class:`ControllerPreset`).  Two presets carry
the same names on every host (``planner_node`` and ``pid_node`` parameter ``guidance``, the
launch file's ``guidance`` argument, ``auv-bangbang demo --guidance`` and ``montecarlo
--guidance``):

* ``open_loop``: the paper's scheme.  Plan once, track the planned pitch with a PID tuned on the
  plan.  On the nominal vehicle it is the time-optimal mission; on a vehicle that is not the
  model it rarely arrives.
* ``closed_loop``: replan every second (none in the last second) from the Kalman-filtered state,
  on the model plus what the filter has learned (disturbance, water current and, on
  ``remus100``, the uncertain constants), and fly each plan's fin schedule with a low-gain pitch
  loop.  Measured on 200 vehicles drawn with every coefficient within 10 %, a vertical current
  and odometry noise, it succeeds in 99 % of REMUS missions where ``open_loop`` succeeds in none.

:data:`RESEARCH` names the variants the evidence in ``docs/guidance.md`` compares them with.
Units: SI, seconds, degrees where the name says so.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
import math
from typing import Optional


__all__ = [
    'GuidanceSettings',
    'ControllerPreset',
    'PRESETS',
    'RESEARCH',
    'GUIDANCE',
    'DEFAULT_GUIDANCE',
    'ESTIMATORS',
    'ESTIMATE_CONSTANTS',
    'CONSTANTS_PRIOR',
    'constants_prior_for',
    'MAX_CONSTANT_CHANGE',
    'FINAL_ARC_MARGIN_DEG',
    'REPLAN_HOLD_BANDWIDTH',
    'DISTURBANCE_WALK',
    'disturbance_walk_for',
    'process_noise_for',
    'constants_walk_for',
    'replan_global_for',
    'first_arc_relax_for',
    'switch_lead_for',
    'replan_lookahead_for',
    'REPLAN_LOOKAHEAD',
    'PROCESS_NOISE',
    'CONSTANTS_WALK',
    'REPLAN_GLOBAL',
    'FIRST_ARC_RELAX_DEG',
    'SWITCH_LEAD',
    'guidance_settings',
    'controller_preset',
    'estimates_constants',
    'final_arc_margin_deg',
]

#: The estimators a guidance may replan on: ``none`` (the measurement itself), ``kalman`` (the
#: offset-free Kalman filter: state, disturbance, current, constants), and the research
#: ``constants`` (the uncertain constants fitted over a window).
ESTIMATORS = ('none', 'kalman', 'constants')

#: Whether the Kalman estimator estimates the uncertain constants as states, per model, by
#: default.  Measured on Monte-Carlo draws (10 % on every coefficient, currents, default noise):
#: REMUS succeeds in 98.0 % and 97.5 % of two sets of 200, against 94.0 % and 92.0 % with the
#: constants attributed at one state.  The paper's vehicle estimates them with a filter that
#: trusts its model (:data:`PROCESS_NOISE`, :data:`CONSTANTS_WALK`): with REMUS's loose filter
#: it succeeded in 17 of 50 draws against 22 with the attribution.
ESTIMATE_CONSTANTS = {'paper': True, 'remus100': True}

#: The Kalman estimator's prior on the constants it estimates, per model: (standard deviation,
#: largest reported change), both relative (other models (0.06, 0.5)); a constant never changes
#: sign.  On REMUS the prior is wide enough for a vehicle of another model family: flying
#: Fossen's REMUS 100 (pitch-stable, its climb 2.8 times as long; offline, 2026-12-23) the
#: planner on Prestero's surfaces at 1.0005 times the vehicle's own optimum noise-free and
#: 1.02 times it with the default noise, where the 10 % prior (0.06, 0.5) arrived at 1.20
#: times it.  On 200 of Prestero's vehicles drawn within 10 % it costs 1 % in time (campaign
#: median 1.014 of their optimum against 1.004) for 99.5 % success (100 %); 0.15 succeeds in
#: only 98.5 %.  On the paper's model the prior is that of a vehicle within 10 % (the standard
#: deviation of a uniform draw in [0.9, 1.1]).
CONSTANTS_PRIOR = {'remus100': (0.3, 1.0), 'paper': (0.2 / math.sqrt(12.0), 0.5)}

#: The largest relative change of a constant an estimate reports, by default.
MAX_CONSTANT_CHANGE = 0.5

#: How far the Kalman estimator lets the model's accelerations be off, per model (u', w' m/s^2,
#: q' rad/s^2 as white noise over each second; other models (0.01, 0.01, 0.5 deg/s^2)), and how
#: fast its constants may change (relative, per square-root second; other models 1e-3).  The
#: paper's vehicles differ from its model only in the constants (the campaigns' draws), and
#: what decides their climb is which constants make the measured pitch acceleration: a filter
#: that lets the model be off by 0.5 deg/s^2 puts there what the constants would tell.
PROCESS_NOISE = {'paper': (1e-4, 1e-4, math.radians(0.005))}
CONSTANTS_WALK = {'paper': 1e-4}

#: The final-arc margin each model replans with by default (deg).  Measured on nominal missions
#: with replanning every 1-2 s: REMUS arrives 1.9 deg too steep with none (its last arc is
#: 4 s of full fin) and within 0.3 deg with 1-3 deg, for 0.1 % in time; on vehicles that are not
#: the model (Monte-Carlo, 50 draws) 3 deg succeeds in 76 % of them against 62 % with 1 deg.
#: The paper's last arc is 15 s long, so a 1 deg margin costs it 3.5 % in time, and it arrives
#: within 0.1 deg without.
FINAL_ARC_MARGIN_DEG = {'paper': 0.0, 'remus100': 3.0}

#: The pitch law's bandwidth (rad/s) of ``closed_loop``'s replans on a hold arc.  A replan on
#: the hold starts a little off the bound (odometry noise, the vehicle's drift over a period),
#: and the first plan's law (2 rad/s, its pitch-rate loop 8 rad/s) answers that offset with a
#: swing of several degrees of fin, every second.  Measured offline on the nominal REMUS with
#: the fin servo and the default odometry noise (3 noise seeds, the filtered pitch loop): the fin
#: travels 115 deg a mission against 203 with 2 rad/s, for 0.1 s of surfacing time noise-free
#: (71.88 s against 71.76 s; plan 71.66 s); 0.4 rad/s travels 107 deg but costs 0.4 s and fails
#: more replans.
REPLAN_HOLD_BANDWIDTH = 0.7

#: How fast each model's Kalman estimator lets the disturbance change by default (m/s^2,
#: m/s^2, rad/s^2 per square-root second; other models 0.01).  Through odometry noise a
#: faster walk passes the noise into every replan's hold fin: on the nominal REMUS (offline, 3
#: noise seeds) the fin travels 84 deg a mission with 0.003 against 95 with 0.01.  With it, the
#: 2 s pitch filter and the last arc's level replanned, 100 % of 200 drawn REMUS vehicles (10 %,
#: currents, noise, the servo) succeed, against 99.0 % before the three.  The paper's vehicle
#: needs the faster walk: its closed_loop campaign falls from 45.0 % to 42.5 % with 0.003.
DISTURBANCE_WALK = {'remus100': 0.003, 'paper': 1e-4}

#: Whether each model's replans also run the global search when the warm start succeeds, and
#: keep the faster plan (default: only when it fails).  A warm start keeps the plan in force's
#: switch structure: a paper vehicle whose fin switched a little early needs a short nose-up
#: pulse first, and the warm start instead ends on one at the surface, 0.7 s later.
REPLAN_GLOBAL = {'paper': True}

#: The pitch relaxation (deg) of each model's replans on the plan's first arc, nose-up, when no
#: schedule of the estimated model reaches the target pitch
#: (:func:`~auv_bangbang.guidance.replanning.replan_surfacing` ``pitch_relax_deg``).  On the
#: paper's vehicles an estimate that cannot reach 10 deg there would keep the first plan's switch
#: seconds too late; a plan to the nearest reachable pitch switches now.
FIRST_ARC_RELAX_DEG = {'paper': 8.0}

#: How many standard deviations of the switch time each model's replans advance the first
#: switch by (:func:`~auv_bangbang.guidance.switch_lead.switch_lead_request`), until a replan
#: has seen the fin nose-down; other models none.  The paper's vehicles arrive steep when the
#: fin switches 0.5 s late, where switching 1 s early costs them 0.4-4 % in time: on 200 drawn
#: vehicles (seed 0, default noise, offline) 0.5 succeeds in 80.6 % of those that can reach the
#: band, against 67.4 % without (0: off; 83.4 % with it since a lone arc moves its level,
#: :data:`~auv_bangbang.guidance.planning.LEVEL_GAIN`).  It costs where the odometry tells the
#: switch well: the nominal demo over topics surfaces at 22.16 s (21.87 s without) with 77 deg
#: of fin travel (21), its early switch corrected by nose-up pulses; noise-free with 5 % more
#: drag moment, 1.041 times its optimum against 1.005.  A lead comes with a lookahead
#: (:data:`REPLAN_LOOKAHEAD`, or of the latency the host measures where that is longer: over
#: topics at 10 times real time, 1.6 s of mission a replan, the nominal vehicle led with 0.5 s
#: arrived at 14.6 deg).
SWITCH_LEAD = {'paper': 0.5}

#: How far ahead (s of mission time) each model's replans that lead the switch plan from: the
#: state the plan in force reaches that long after the odometry, the answer flying that stretch
#: of the plan in force first (:mod:`~auv_bangbang.guidance.lookahead`; other models, and replans
#: that lead nothing: none).  An answer that arrives within it is flown as planned, wherever its
#: switch falls.  Over topics at twice real time (replans of about 0.16 s, 0.3 s of mission), a
#: paper vehicle with 5 % more drag moment led by 0.5 surfaced at 21.33 s, off 10 deg, without
#: it, where the offline loop arrives at 22.34 s; with 0.5 s the two agree within 1-2 %.
REPLAN_LOOKAHEAD = {'paper': 0.5}


def _finite(value) -> bool:
    return isinstance(value, (int, float)) and math.isfinite(value)


def estimates_constants(model_name: str, value=None) -> bool:
    """
    Return whether the Kalman estimator estimates the uncertain constants.

    ``value``: True or ``'on'``, False or ``'off'``, None or ``'auto'`` (the model's default,
    :data:`ESTIMATE_CONSTANTS`).
    """
    if value is None or value == 'auto':
        return ESTIMATE_CONSTANTS.get(model_name, False)
    if isinstance(value, bool):
        return value
    if value in ('on', 'off'):
        return value == 'on'
    raise ValueError(f'estimate_constants must be on, off, auto or a bool, got {value!r}')


def disturbance_walk_for(model_name: str, value: Optional[float] = None) -> float:
    """Return ``value``, or the model's default disturbance walk when None or <= 0."""
    if value is None or value <= 0:
        return DISTURBANCE_WALK.get(model_name, 0.01)
    return float(value)


def _model_default(table: dict, model_name: str, value, default):
    return table.get(model_name, default) if value is None or value < 0 else value


def process_noise_for(model_name: str) -> tuple:
    """Return the model's Kalman process noise (u', w' m/s^2, q' rad/s^2 per square-root s)."""
    return PROCESS_NOISE.get(model_name, (0.01, 0.01, math.radians(0.5)))


def constants_walk_for(model_name: str) -> float:
    """Return how fast the model's estimated constants may change (relative per square-root s)."""
    return CONSTANTS_WALK.get(model_name, 1e-3)


def replan_global_for(model_name: str, value: Optional[bool] = None) -> bool:
    """Return ``value``, or whether the model's replans always run the global search."""
    return REPLAN_GLOBAL.get(model_name, False) if value is None else bool(value)


def first_arc_relax_for(model_name: str, value: Optional[float] = None) -> float:
    """Return ``value``, or the model's first-arc pitch relaxation (deg), when None or < 0."""
    return float(_model_default(FIRST_ARC_RELAX_DEG, model_name, value, 0.0))


def switch_lead_for(model_name: str, value: Optional[float] = None) -> float:
    """Return ``value``, or the model's switch lead (standard deviations), when None or < 0."""
    return float(_model_default(SWITCH_LEAD, model_name, value, 0.0))


def replan_lookahead_for(model_name: str, value: Optional[float] = None, lead=0.0) -> float:
    """
    Return ``value``, or when None or < 0 the model's replan lookahead (s) if ``lead`` > 0.

    ``lead``: the switch lead (standard deviations) the replans fly with.
    """
    if value is None or value < 0:
        return float(REPLAN_LOOKAHEAD.get(model_name, 0.0)) if lead > 0 else 0.0
    return float(value)


def constants_prior_for(model_name: str) -> tuple:
    """Return the model's constants prior (relative standard deviation, largest change)."""
    return CONSTANTS_PRIOR.get(model_name, (0.06, MAX_CONSTANT_CHANGE))


def final_arc_margin_deg(model_name: str, value: Optional[float] = None) -> float:
    """Return ``value``, or the model's default final-arc margin (deg) when None or < 0."""
    if value is None or value < 0:
        return FINAL_ARC_MARGIN_DEG.get(model_name, 0.0)
    return float(value)


@dataclass(frozen=True)
class GuidanceSettings:
    """
    What a guidance does between plans (plain data, picklable).

    ``replan_period`` (s of mission time; 0: plan once) and ``replan_freeze`` (no replans in
    the plan's last that many s): the receding horizon.  ``estimator`` (:data:`ESTIMATORS`):
    what replans start from and plan on.  ``state_filter``: with ``none`` or
    ``constants`` the replans still start from a Kalman-filtered state (``kalman`` always
    does).  ``disturbance_walk`` (m/s^2, m/s^2, rad/s^2 per square-root second) and
    ``current_walk`` (m/s per square-root second; 0: no current estimated): how fast the
    Kalman estimator's disturbance (None: the model's default, :data:`DISTURBANCE_WALK`) and
    water current may change.  ``estimate_constants``: it
    estimates the uncertain constants as states (None: the model's default,
    :data:`ESTIMATE_CONSTANTS`); otherwise, with ``attribute_disturbance``, each replan
    explains the disturbance by changes of those constants at one state.
    ``estimator_window`` (s): the research constants estimator's window.
    ``final_arc_margin_deg``: replans plan their last arc this far inside the fin limit (None:
    the model's default, :data:`FINAL_ARC_MARGIN_DEG`); ``pitch_relax_deg``: how far a replan
    may move its aim when the target pitch is out of reach (0: never);
    ``replan_hold_bandwidth`` (rad/s; 0: the first plan's,
    :data:`~auv_bangbang.vehicle.dynamics.HOLD_BANDWIDTH`): the pitch law of the replans' hold
    arcs (:data:`REPLAN_HOLD_BANDWIDTH`).  ``replan_global``: replans also run the global search
    and keep the faster plan (None: the model's default, :data:`REPLAN_GLOBAL`);
    ``first_arc_relax_deg``: the pitch relaxation of replans on the plan's first, nose-up arc
    (None: :data:`FIRST_ARC_RELAX_DEG`); ``switch_lead``: replans advance the first switch by
    that many standard deviations of its time, as the Kalman estimator's constants leave it,
    until the fin has been nose-down (None: :data:`SWITCH_LEAD`; 0: off).
    ``replan_lookahead`` (s of mission time): replans start from the state the plan in force
    reaches that long after the odometry (None: :data:`REPLAN_LOOKAHEAD` with a switch lead, else
    0: the odometry's).
    """

    replan_period: float = 0.0
    replan_freeze: float = 3.0
    estimator: str = 'none'
    state_filter: bool = False
    disturbance_walk: Optional[float] = 0.01
    current_walk: float = 1e-2
    estimate_constants: Optional[bool] = None
    attribute_disturbance: bool = True
    estimator_window: float = 30.0
    final_arc_margin_deg: Optional[float] = None
    pitch_relax_deg: float = 0.0
    replan_hold_bandwidth: float = 0.0
    replan_global: Optional[bool] = None
    first_arc_relax_deg: Optional[float] = None
    switch_lead: Optional[float] = None
    replan_lookahead: Optional[float] = None

    def __post_init__(self):
        checks = (
            (
                _finite(self.replan_period) and 0 <= self.replan_period <= 600,
                f'replan_period must be in [0, 600] s (0: plan once), got {self.replan_period}',
            ),
            (
                _finite(self.replan_freeze) and 0 <= self.replan_freeze <= 600,
                f'replan_freeze must be in [0, 600] s, got {self.replan_freeze}',
            ),
            (
                self.estimator in ESTIMATORS,
                f'estimator must be one of {ESTIMATORS}, got {self.estimator!r}',
            ),
            (
                self.disturbance_walk is None
                or (_finite(self.disturbance_walk) and self.disturbance_walk > 0),
                f'disturbance_walk must be > 0 or None, got {self.disturbance_walk}',
            ),
            (
                _finite(self.current_walk) and self.current_walk >= 0,
                f'current_walk must be >= 0, got {self.current_walk}',
            ),
            (
                self.estimate_constants in (None, True, False),
                f'estimate_constants must be None, True or False, got {self.estimate_constants!r}',
            ),
            (
                _finite(self.estimator_window) and self.estimator_window > 0,
                f'estimator_window must be > 0 s, got {self.estimator_window}',
            ),
            (
                self.final_arc_margin_deg is None
                or (_finite(self.final_arc_margin_deg) and self.final_arc_margin_deg >= 0),
                f'final_arc_margin_deg must be >= 0 deg or None, got {self.final_arc_margin_deg}',
            ),
            (
                _finite(self.pitch_relax_deg) and 0 <= self.pitch_relax_deg <= 30,
                f'pitch_relax_deg must be in [0, 30] deg, got {self.pitch_relax_deg}',
            ),
            (
                self.replan_global in (None, True, False),
                f'replan_global must be None, True or False, got {self.replan_global!r}',
            ),
            (
                self.first_arc_relax_deg is None
                or (_finite(self.first_arc_relax_deg) and 0 <= self.first_arc_relax_deg <= 30),
                'first_arc_relax_deg must be in [0, 30] deg or None, '
                f'got {self.first_arc_relax_deg}',
            ),
            (
                self.switch_lead is None
                or (_finite(self.switch_lead) and 0 <= self.switch_lead <= 5),
                'switch_lead must be in [0, 5] standard deviations or None, '
                f'got {self.switch_lead}',
            ),
            (
                self.replan_lookahead is None
                or (_finite(self.replan_lookahead) and 0 <= self.replan_lookahead <= 10),
                'replan_lookahead must be in [0, 10] s or None, '
                f'got {self.replan_lookahead}',
            ),
            (
                _finite(self.replan_hold_bandwidth) and 0 <= self.replan_hold_bandwidth <= 100,
                "replan_hold_bandwidth must be in [0, 100] rad/s (0: the first plan's), "
                f'got {self.replan_hold_bandwidth}',
            ),
        )
        for ok, message in checks:
            if not ok:
                raise ValueError(message)

    @property
    def replans(self) -> bool:
        """Whether this guidance replans at all (a period > 0)."""
        return self.replan_period > 0


@dataclass(frozen=True)
class ControllerPreset:
    """
    The pitch controller a guidance flies (``pid_node``'s parameters).

    ``mode`` (``pid``, ``feedforward``, ``feedforward_pid``), the gains ``kp`` (rad of fin per
    rad of pitch error), ``ki`` (1/s), ``kd`` (s), ``reference_rate``, ``pitch_filter_tau`` (s;
    the complementary pitch filter, :mod:`~auv_bangbang.control.tracking`); with ``tuned``, a host
    that can tune (the demo, a campaign) tunes the controller on the plan by IPSO-SQP instead,
    and these gains are what ``pid_node`` flies when nobody does.
    """

    mode: str
    kp: float
    ki: float
    kd: float
    reference_rate: bool = True
    tuned: bool = False
    pitch_filter_tau: float = 0.0

    def parameters(self) -> dict:
        """Return the ``pid_node`` parameters of this controller."""
        return {
            'mode': self.mode,
            'kp': self.kp,
            'ki': self.ki,
            'kd': self.kd,
            'reference_rate': self.reference_rate,
            'pitch_filter_tau': self.pitch_filter_tau,
        }


#: The gains of ``auv-bangbang tune-pid`` on the ``paper`` plan from 50 m (seed 0, 20 Hz, one
#: control period of measurement delay, derivative plus the plan's pitch rate): ISE 1.71e-8
#: rad^2 s against 7.69e-5 for the paper's own (-600, 0, -285.2014).
TUNED_PAPER_PID = ControllerPreset('pid', -313.2759, -694.9364, -974.6753, True, tuned=True)

#: The campaign's controller: the planned fin schedule plus a low-gain pitch loop (3 deg of fin
#: per deg of error) on the pitch filtered with the measured rate over 2 s.  Under odometry
#: noise the replans do the correcting; gains tuned on the noise-free nominal plan turn the
#: noise into a saturating fin.  The filter: on the nominal REMUS with the fin servo and the
#: default noise (offline, 3 noise seeds) the fin travels 203 deg a mission against 381
#: unfiltered, about as little as with the true pitch in the loop (196 deg); with the gentle
#: hold-arc replans and the last arc's level replanned, 2 s travels 95 deg against 104 with
#: 0.5 s (``bench/bench_noise_travel.py``).
LOW_GAIN_FEEDFORWARD = ControllerPreset(
    'feedforward_pid', -3.0, 0.0, 0.0, True, pitch_filter_tau=2.0
)

#: The presets: (guidance, controller) by name.
PRESETS = {
    'open_loop': (GuidanceSettings(), TUNED_PAPER_PID),
    'closed_loop': (
        GuidanceSettings(
            replan_period=1.0,
            replan_freeze=1.0,
            estimator='kalman',
            replan_hold_bandwidth=REPLAN_HOLD_BANDWIDTH,
            disturbance_walk=None,
        ),
        LOW_GAIN_FEEDFORWARD,
    ),
}

#: Research variants of ``closed_loop`` (docs/guidance.md has their evidence): ``replan``
#: replans from the measurement on the nominal model (what the estimator adds: on 200 drawn
#: vehicles 25.0 % of paper missions succeed against 42.5 %, 47.0 % of REMUS missions against
#: 99.0 %); ``replan_estimator`` on the model with its constants fitted over the last 30 s
#: (51.0 % on paper, 47.5 % on REMUS).
RESEARCH = {
    'replan': (replace(PRESETS['closed_loop'][0], estimator='none'), LOW_GAIN_FEEDFORWARD),
    'replan_estimator': (
        replace(PRESETS['closed_loop'][0], estimator='constants'),
        LOW_GAIN_FEEDFORWARD,
    ),
}

#: Every guidance name a host accepts, presets first.
GUIDANCE = tuple(PRESETS) + tuple(RESEARCH)
#: The guidance the nodes, the launch file and the demo fly unless told otherwise.
DEFAULT_GUIDANCE = 'closed_loop'

_FIELDS = tuple(f.name for f in fields(GuidanceSettings))


def _named(name: str) -> tuple:
    try:
        return {**PRESETS, **RESEARCH}[name]
    except KeyError:
        raise ValueError(f'guidance must be one of {list(GUIDANCE)}, got {name!r}') from None


def guidance_settings(name: str, **changes) -> GuidanceSettings:
    """
    Return the settings of guidance ``name`` with ``changes`` (a value None keeps the preset's).

    ``changes`` are :class:`GuidanceSettings` fields.
    """
    settings = _named(name)[0]
    unknown = sorted(set(changes) - set(_FIELDS))
    if unknown:
        raise ValueError(f'unknown guidance option(s): {", ".join(unknown)}')
    given = {k: v for k, v in changes.items() if v is not None}
    return replace(settings, **given) if given else settings


def controller_preset(name: str) -> ControllerPreset:
    """Return the controller guidance ``name`` is flown with."""
    return _named(name)[1]
