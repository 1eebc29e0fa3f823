"""
The guidance of one mission: the plan in force, when to replan it, from what (no ROS).

:class:`Guidance` is the one object ``planner_node`` and the offline mission loop
(:func:`~auv_bangbang.guidance.offline.fly_mission`) host.  It owns

* an :class:`Estimator`: what is known of the vehicle beyond each measurement (nothing, a Kalman
  filter of the state with the disturbance, the water current and the constants, or the
  research constants estimator), fed odometry by :meth:`Guidance.measured` and fin feedback by
  :meth:`Guidance.fin_applied`;
* the receding horizon (:class:`~auv_bangbang.guidance.receding_horizon.RecedingHorizon`): the plan
  in force, the period, the freeze;
* the margins a replan plans with.

A host answers it with solves::

    guidance.start(stamp, request, plan)          # the plan asked for from the live state
    guidance.measured(stamp, state)               # every odometry
    if guidance.due(stamp, state):
        replan = guidance.replan(stamp, state)    # the request to solve
        guidance.adopt(stamp, solve_replan(replan.request))   # the plan, or its failure

The solve stays where the host runs it: in-process offline, in a worker process on the node.
Named settings (``open_loop``, ``closed_loop``, ...) are in :mod:`auv_bangbang.guidance.presets`.
Units: SI, radians; stamps are seconds of the mission clock.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
import math
from typing import Optional

import numpy as np

from .kalman import StateFilter
from .observers import ConstantsEstimator
from .planning import (
    ReplanRequest,
    request_model,
    SurfacingRequest,
    with_estimate,
    with_filter_estimate,
)
from .presets import (
    disturbance_walk_for,
    estimates_constants,
    final_arc_margin_deg,
    first_arc_relax_for,
    GuidanceSettings,
    replan_global_for,
    replan_lookahead_for,
    switch_lead_for,
)
from .receding_horizon import fallback_options, flies_nose_down, RecedingHorizon
from ..vehicle.surfacing import replan_arc_upper


__all__ = [
    'Estimator',
    'StateFeedback',
    'KalmanEstimator',
    'ObserverEstimator',
    'make_estimator',
    'Guidance',
    'Replan',
    'LATENCY_MARGIN',
    'LATENCY_WINDOW',
]


class Estimator:
    """
    What a guidance knows of the vehicle beyond the latest measurement (the base class).

    Odometry comes by :meth:`measured` and the fin held up to each stamp by :meth:`fin_applied`
    (paired by stamp), or already paired by :meth:`add`.  :meth:`state_at` is the state a replan
    starts from (None: the measurement itself), :meth:`plan_on` the request planned on what was
    learned.
    """

    #: whether :meth:`state_at` answers a filtered state once it has one
    filters = False

    def measured(self, stamp: float, state) -> None:
        """Take the odometry ``state`` [u, w, q, theta, x, z] measured at ``stamp`` (s)."""

    def fin_applied(self, stamp: float, fin: float) -> None:
        """Take the fin (rad) held over the interval that ends at ``stamp`` (s)."""

    def add(self, stamp: float, state, fin: float) -> None:
        """Take odometry already paired with the fin held up to it."""

    def state_at(self, stamp: float) -> Optional[np.ndarray]:
        """Return the estimated state at ``stamp``, or None: start from the measurement."""
        return None

    def plan_on(self, request: SurfacingRequest) -> SurfacingRequest:
        """Return ``request`` planned on what was learned of the vehicle."""
        return request

    @property
    def disturbance(self) -> Optional[np.ndarray]:
        """Return the disturbance [u', w', q'] (SI) seen, before any share of it is explained."""
        return None

    def constants_covariance(self) -> Optional[tuple]:
        """Return (names, covariance rows) of the constants estimated as states, or None."""
        return None

    @property
    def started(self) -> bool:
        """Whether a filtered estimate exists yet."""
        return False


class StateFeedback(Estimator):
    """No estimator: replans start from the measurement, on the planner's model."""


class KalmanEstimator(Estimator):
    """
    Replans from the state a :class:`~auv_bangbang.guidance.kalman.StateFilter` estimates.

    An offset-free filter (``state_filter.n_disturbance``) also gives the model the replans plan
    on: the disturbance, the current and the constants it estimates
    (:func:`~auv_bangbang.guidance.planning.with_filter_estimate`; with ``attribute`` and no
    constants estimated, the disturbance explained by them at one state).  A filter of the state
    alone predicts with the model of each replan.
    """

    filters = True

    def __init__(self, state_filter: StateFilter, attribute: bool = True):
        self.filter = state_filter
        self.attribute = bool(attribute)

    def measured(self, stamp, state):
        self.filter.measured(stamp, state)

    def fin_applied(self, stamp, fin):
        self.filter.fin_applied(stamp, fin)

    def add(self, stamp, state, fin):
        self.filter.add(stamp, state, fin)

    def state_at(self, stamp):
        return self.filter.state_at(stamp)

    def plan_on(self, request):
        if self.filter.n_disturbance:
            return with_filter_estimate(request, self.filter, self.attribute)
        self.filter.set_model(request_model(request))  # on from now with what the replan assumes
        return request

    @property
    def disturbance(self):
        return self.filter.disturbance if self.filter.n_disturbance else None

    def constants_covariance(self):
        covariance = self.filter.constants_covariance()
        if covariance is None:
            return None
        return self.filter.constant_names, tuple(tuple(float(v) for v in r) for r in covariance)

    @property
    def started(self):
        return self.filter.x is not None


class ObserverEstimator(Estimator):
    """
    Replans on the model with what a windowed observer fits (research).

    ``observer``: a :class:`~auv_bangbang.guidance.observers.ConstantsEstimator` (constant
    factors, guidance ``replan_estimator``) or a
    :class:`~auv_bangbang.guidance.observers.DisturbanceEstimator` (a disturbance [u', w',
    q']); ``state_filter``: a :class:`KalmanEstimator` of the state alone that replans start
    from, or None (the measurement).
    """

    def __init__(self, observer, state_filter: Optional[KalmanEstimator] = None):
        self.observer = observer
        self.state_filter = state_filter
        self.filters = state_filter is not None

    def _parts(self):
        return tuple(p for p in (self.observer, self.state_filter) if p is not None)

    def measured(self, stamp, state):
        for part in self._parts():
            part.measured(stamp, state)

    def fin_applied(self, stamp, fin):
        for part in self._parts():
            part.fin_applied(stamp, fin)

    def add(self, stamp, state, fin):
        for part in self._parts():
            part.add(stamp, state, fin)

    def state_at(self, stamp):
        return None if self.state_filter is None else self.state_filter.state_at(stamp)

    def plan_on(self, request):
        request = with_estimate(request, self.observer.estimate())
        if self.state_filter is not None:
            request = self.state_filter.plan_on(request)
        return request

    @property
    def started(self):
        return self.state_filter is not None and self.state_filter.started


def make_estimator(settings: GuidanceSettings, model, noise) -> Estimator:
    """
    Return the estimator ``settings`` asks for, on ``model`` (the planner's nominal model).

    ``noise``: the odometry's standard deviations in state order (u, w m/s, q rad/s, theta rad,
    x, z m), which the Kalman filter weighs the measurements with.
    """
    if settings.estimator == 'kalman':
        return KalmanEstimator(
            StateFilter.offset_free(
                model,
                noise,
                disturbance_walk_for(model.name, settings.disturbance_walk),
                settings.current_walk,
                estimates_constants(model.name, settings.estimate_constants),
            ),
            settings.attribute_disturbance,
        )
    plain = KalmanEstimator(StateFilter(model, noise=noise)) if settings.state_filter else None
    if settings.estimator == 'constants':
        return ObserverEstimator(ConstantsEstimator(model, settings.estimator_window), plain)
    return StateFeedback() if plain is None else plain


@dataclass(frozen=True)
class Replan:
    """
    One replan to solve, and what it was made from.

    ``request`` is the :class:`~auv_bangbang.guidance.planning.ReplanRequest`; ``stamp`` (s) of the
    odometry it starts at, ``start`` the state it starts from ([u, w, q, theta, x, z],
    filtered or measured), ``filtered`` whether that is a filter's estimate, ``elapsed`` (s)
    of the plan in force flown, ``disturbance`` the disturbance the estimator sees (None: none
    estimated), ``estimated_constants`` the constant entries the request plans on beyond the
    plan's own.
    """

    request: ReplanRequest
    stamp: float
    start: np.ndarray
    filtered: bool
    elapsed: float
    disturbance: Optional[tuple]
    estimated_constants: tuple

    def report(self) -> dict:
        """Return what a replan's diagnostics carry about its request (SI)."""
        base = self.request.base
        seen = base.disturbance if self.disturbance is None else self.disturbance
        return {
            'elapsed': self.elapsed,
            'start_state': self.start,
            'start_filtered': self.filtered,
            'disturbance': [float(v) for v in seen],
            'planned_disturbance': list(base.disturbance),
            'current': list(base.current),
            'estimated_constants': list(self.estimated_constants),
        }


#: Where the largest of the latest :data:`LATENCY_WINDOW` replans' latencies (s of mission
#: time, as the host saw them) exceeds a guidance's lookahead, its replans look this many times
#: that latency ahead instead.
LATENCY_MARGIN = 1.25
LATENCY_WINDOW = 5


class Guidance:
    """
    The plan in force and its receding horizon, an estimator, the margins; see the module.

    ``settings``: a :class:`~auv_bangbang.guidance.presets.GuidanceSettings`; ``estimator``: an
    :class:`Estimator` (default: :func:`make_estimator` needs a model, so build with
    :meth:`for_model`); ``model_name`` sets the default final-arc margin.
    """

    def __init__(self, settings: GuidanceSettings, estimator: Estimator, model_name: str):
        self.settings = settings
        self.estimator = estimator
        self.model_name = model_name
        self.horizon = RecedingHorizon(settings.replan_period, settings.replan_freeze)
        self.request: Optional[SurfacingRequest] = None  # the plan in force's request
        self.replans = 0  # attempted
        self.failures = 0
        self.switched = False  # a replan has seen the plan in force nose-down
        self.latencies: list = []  # s of mission time from the latest replans to their answers

    @classmethod
    def for_model(cls, settings: GuidanceSettings, model, noise) -> 'Guidance':
        """Return the guidance of ``settings`` on ``model``, its filter weighing ``noise``."""
        return cls(settings, make_estimator(settings, model, noise), model.name)

    # ---- feedback ---------------------------------------------------------------------------
    def measured(self, stamp: float, state) -> None:
        """Take odometry: ``state`` [u, w, q, theta, x, z] measured at ``stamp`` (s)."""
        self.estimator.measured(stamp, state)

    def fin_applied(self, stamp: float, fin: float) -> None:
        """Take fin feedback: ``fin`` (rad) held over the interval that ends at ``stamp``."""
        self.estimator.fin_applied(stamp, fin)

    def add(self, stamp: float, state, fin: float) -> None:
        """Take odometry already paired with the fin held up to it (no fin feedback)."""
        self.estimator.add(stamp, state, fin)

    # ---- the plan in force ------------------------------------------------------------------
    def start(self, stamp: float, request: SurfacingRequest, plan: dict) -> None:
        """
        Take the plan in force: ``plan`` (a solve's answer) for ``request``, from ``stamp``.

        Replans keep ``request``'s target, bounds and search, from a new start.
        """
        self.request = request
        self.switched = False
        self.horizon.adopt(stamp, plan['arcs'], plan['controls'], plan['t_f'])

    def drop(self) -> None:
        """Drop the plan in force: no replans until :meth:`start`."""
        self.request = None
        self.horizon.drop()

    @property
    def plan(self) -> Optional[tuple]:
        """Return the plan in force, (stamp s, arcs s, controls rad, t_f s), or None."""
        return self.horizon.plan

    @property
    def planned_surfacing(self) -> Optional[float]:
        """Return the stamp (s) at which the plan in force surfaces, or None."""
        plan = self.horizon.plan
        return None if plan is None else plan[0] + plan[3]

    def learned_request(self, request: SurfacingRequest) -> Optional[SurfacingRequest]:
        """
        Return ``request`` planned on the vehicle as learned so far, or None: nothing learned.

        The estimator's model (its constants, disturbance and current), with a replan's longest
        arcs (:func:`~auv_bangbang.vehicle.surfacing.replan_arc_upper`): the vehicle learned may
        climb far longer than the first plan.  Its optimum, against the
        vehicle's own, tells how far the learned model is from the vehicle.
        """
        learned = self.estimator.plan_on(request)
        if learned == request:
            return None
        return replace(learned, arc_upper=replan_arc_upper(request.model, request.start[5]))

    def configure(self, settings: GuidanceSettings) -> None:
        """Take new settings for the horizon and the margins from now on (not the estimator)."""
        self.settings = settings
        self.horizon.period = settings.replan_period
        self.horizon.freeze = settings.replan_freeze

    # ---- replans ----------------------------------------------------------------------------
    def start_state(self, stamp: float, state) -> np.ndarray:
        """Return the state a replan at ``stamp`` starts from: filtered, else ``state``."""
        estimate = self.estimator.state_at(stamp)
        return np.asarray(state, dtype=float) if estimate is None else estimate

    def due(self, stamp: float, state) -> bool:
        """Return whether a replan from odometry ``state`` at ``stamp`` is due."""
        plan = self.horizon.plan
        if self.request is None or plan is None or self.horizon.period <= 0:
            return False
        x0 = self.start_state(stamp, state)
        return bool(np.all(np.isfinite(x0)) and stamp > plan[0] and self.horizon.due(stamp, x0[5]))

    def replan(self, stamp: float, state) -> Replan:
        """
        Return the replan from odometry ``state`` at ``stamp`` (s), recorded as attempted.

        The request starts from :meth:`start_state`, keeps the plan in force's target and
        search (its time budget cut to the period: :func:`~auv_bangbang.guidance.receding_horizon.
        fallback_options`), plans on what the estimator learned with the settings' hold-arc
        bandwidth, and is warm-started from the plan in force with the final-arc margin and the
        pitch relaxation of the settings; with a lookahead, from where the plan in force takes
        the vehicle that long on (:mod:`~auv_bangbang.guidance.lookahead`).
        """
        if self.request is None or self.horizon.plan is None:
            raise RuntimeError('no plan in force to replan')
        x0 = self.start_state(stamp, state)
        self.horizon.attempted(stamp)
        self.replans += 1
        _, arcs, controls, _ = self.horizon.plan
        elapsed = self.horizon.elapsed(stamp)
        base = replace(
            self.request,
            start=tuple(float(v) for v in x0),
            options=fallback_options(self.request.options, self.horizon.period),
            hold_bandwidth=self.settings.replan_hold_bandwidth,
        )
        seen = self.estimator.disturbance
        base = self.estimator.plan_on(base)
        margin = final_arc_margin_deg(self.model_name, self.settings.final_arc_margin_deg)
        own = set(self.request.constants)
        relax = self.settings.pitch_relax_deg
        lead = switch_lead_for(self.model_name, self.settings.switch_lead)
        lookahead = replan_lookahead_for(self.model_name, self.settings.replan_lookahead, lead)
        latency = max(self.latencies, default=0.0)
        if 0 < lookahead < latency:  # past the latency the host has shown, with a margin
            lookahead = LATENCY_MARGIN * latency
        if flies_nose_down(arcs, controls, elapsed):
            self.switched = True
        if controls[0] < 0 and elapsed + lookahead < arcs[0]:  # planned on the first arc, nose-up
            first = first_arc_relax_for(self.model_name, self.settings.first_arc_relax_deg)
            relax = max(relax, first)
        # the lead until the fin has been nose-down: led again after the switch, the vehicle
        # holds the fin nose-down while its estimate asks for a nose-up pulse (the nominal paper
        # vehicle: 23.66 s against 22.14 s)
        lead = 0.0 if self.switched else lead
        known = self.estimator.constants_covariance() if lead > 0 else None
        return Replan(
            request=ReplanRequest(
                base,
                tuple(arcs),
                tuple(controls),
                elapsed,
                math.radians(margin),
                relax,
                global_search=replan_global_for(self.model_name, self.settings.replan_global),
                switch_lead=lead if known else 0.0,
                lead_constants=known or (),
                lookahead=lookahead,
            ),
            stamp=float(stamp),
            start=x0,
            filtered=self.estimator.filters and self.estimator.started,
            elapsed=elapsed,
            disturbance=None if seen is None else tuple(float(v) for v in seen),
            estimated_constants=tuple(e for e in base.constants if e not in own),
        )

    def adopt(self, stamp: float, result: dict, now: Optional[float] = None) -> bool:
        """
        Take a replan's answer (a solve's plain data) at ``stamp``; return whether it is adopted.

        A failed replan keeps the plan in force and is counted in :attr:`failures`.  ``now``
        (s of the mission clock, None: ``stamp``): when the answer came; a guidance that
        looks ahead looks past the latest :data:`LATENCY_WINDOW` latencies
        (:data:`LATENCY_MARGIN`).
        """
        latency = 0.0 if now is None else float(now) - float(stamp)
        if math.isfinite(latency):
            self.latencies = (self.latencies + [max(0.0, latency)])[-LATENCY_WINDOW:]
        if not result.get('success'):
            self.failures += 1
            return False
        self.horizon.adopt(stamp, result['arcs'], result['controls'], result['t_f'])
        return True
