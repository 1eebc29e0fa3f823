"""The Guidance the planner node and the offline loop host, and the named presets."""

from dataclasses import replace
import math
from pathlib import Path

from auv_bangbang.guidance.guidance import (
    Guidance,
    KalmanEstimator,
    LATENCY_MARGIN,
    make_estimator,
    ObserverEstimator,
    StateFeedback,
)
from auv_bangbang.guidance.observers import ConstantsEstimator
from auv_bangbang.guidance.planning import (
    PLANNER_SEARCH,
    ReplanRequest,
    request_model,
    SurfacingRequest,
)
from auv_bangbang.guidance.presets import (
    controller_preset,
    DEFAULT_GUIDANCE,
    GUIDANCE,
    guidance_settings,
    GuidanceSettings,
    PRESETS,
    REPLAN_HOLD_BANDWIDTH,
)
from auv_bangbang.vehicle.dynamics import HOLD_BANDWIDTH
from auv_bangbang.vehicle.models import make_model
from auv_bangbang.vehicle.truth import DEFAULT_NOISE, SensorModel, TruthSimulator
import numpy as np
import pytest


#: a plan in force: 10 s of nose-up fin, then 5 s nose-down (s, rad)
PLAN = {'arcs': [10.0, 5.0], 'controls': [-0.12, 0.12], 't_f': 15.0, 'success': True}
NOISE = SensorModel(noise=DEFAULT_NOISE).state_noise()


def request(model='paper', **changes) -> SurfacingRequest:
    start = tuple(make_model(model).start)
    return SurfacingRequest(
        model=model,
        constants=(),
        fin_limit=math.radians(7.0),
        start=start,
        pitch_deg=10.0,
        options={**PLANNER_SEARCH, 'time_budget': 30.0},
        **changes,
    )


def state(depth=40.0):
    x = make_model('paper').start.copy()
    x[5] = depth
    return x


def test_the_presets_carry_the_same_names_everywhere():
    assert tuple(PRESETS) == ('open_loop', 'closed_loop') and DEFAULT_GUIDANCE == 'closed_loop'
    assert GUIDANCE[:2] == ('open_loop', 'closed_loop') and len(set(GUIDANCE)) == len(GUIDANCE)
    open_loop, closed_loop = guidance_settings('open_loop'), guidance_settings('closed_loop')
    assert not open_loop.replans and open_loop.estimator == 'none'
    assert (closed_loop.replan_period, closed_loop.replan_freeze) == (1.0, 1.0)
    assert closed_loop.estimator == 'kalman' and closed_loop.attribute_disturbance
    # each with the controller it was measured with
    assert controller_preset('closed_loop').parameters() == {
        'mode': 'feedforward_pid',
        'kp': -3.0,
        'ki': 0.0,
        'kd': 0.0,
        'reference_rate': True,
        'pitch_filter_tau': 2.0,
    }
    assert closed_loop.replan_hold_bandwidth == REPLAN_HOLD_BANDWIDTH < HOLD_BANDWIDTH
    assert open_loop.replan_hold_bandwidth == 0.0
    assert controller_preset('open_loop').pitch_filter_tau == 0.0
    assert controller_preset('open_loop').tuned and controller_preset('open_loop').mode == 'pid'
    # research options change a preset, None keeps its value; bad ones say why
    changed = guidance_settings('closed_loop', replan_period=2.0, estimator=None)
    assert changed == replace(closed_loop, replan_period=2.0)
    with pytest.raises(ValueError, match='guidance must be one of'):
        guidance_settings('replan_kalman')
    with pytest.raises(ValueError, match='unknown guidance option'):
        guidance_settings('closed_loop', period=1.0)
    for bad in (
        {'replan_period': -1.0},
        {'replan_freeze': math.nan},
        {'estimator': 'observer'},
        {'pitch_relax_deg': 40.0},
        {'final_arc_margin_deg': -2.0},
        {'estimate_constants': 'sometimes'},
        {'replan_hold_bandwidth': -0.5},
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            GuidanceSettings(**bad)


def test_each_estimator_is_an_object_the_settings_choose():
    model = make_model('remus100')
    closed = make_estimator(guidance_settings('closed_loop'), model, NOISE)
    assert isinstance(closed, KalmanEstimator) and closed.filters
    assert closed.filter.n_disturbance == 3 and closed.filter.n_current == 2
    assert closed.filter.n_constants == len(model.uncertain_constants())  # remus100's default
    paper = make_estimator(guidance_settings('closed_loop'), make_model('paper'), NOISE)
    assert paper.filter.n_constants == len(make_model('paper').uncertain_constants())
    # the paper's vehicles differ from the model only in the constants: the filter trusts it
    q_noise = (closed.filter.process_density[2, 2], paper.filter.process_density[2, 2])
    assert q_noise[1] < 1e-3 * q_noise[0]
    assert isinstance(make_estimator(guidance_settings('open_loop'), model, NOISE), StateFeedback)
    assert isinstance(make_estimator(guidance_settings('replan'), model, NOISE), StateFeedback)
    fitted = make_estimator(guidance_settings('replan_estimator', state_filter=True), model, NOISE)
    assert isinstance(fitted, ObserverEstimator) and fitted.filters
    assert isinstance(fitted.observer, ConstantsEstimator)
    plain = make_estimator(guidance_settings('replan', state_filter=True), model, NOISE)
    assert isinstance(plain, KalmanEstimator) and plain.filter.n_disturbance == 0


def test_no_replan_before_a_plan_nor_when_planning_once():
    model = make_model('paper')
    for name in GUIDANCE:
        guidance = Guidance.for_model(guidance_settings(name), model, NOISE)
        assert not guidance.due(5.0, state())  # no plan in force
    once = Guidance.for_model(guidance_settings('open_loop'), model, NOISE)
    once.start(0.0, request(), PLAN)
    assert once.plan[3] == 15.0 and not any(once.due(t, state()) for t in np.arange(0, 15, 0.05))


def test_a_replan_is_due_every_period_and_asks_what_the_plan_in_force_asked():
    settings = guidance_settings('replan', replan_period=2.0, replan_freeze=3.0)
    guidance = Guidance.for_model(settings, make_model('remus100'), NOISE)
    base = request('remus100')
    guidance.start(100.0, base, PLAN)
    assert not guidance.due(101.0, state()) and guidance.due(102.0, state())
    replan = guidance.replan(102.0, state(38.0))
    job = replan.request
    assert isinstance(job, ReplanRequest) and guidance.replans == 1
    # from the measurement (no estimator), the plan in force's target, bounds and search, its
    # budget cut to the period, the hold arcs' gentler law; warm-started from the schedule 2 s
    # into it; remus100's default final-arc margin
    assert job.base == replace(
        base,
        start=tuple(state(38.0)),
        options={**base.options, 'time_budget': 2.0},
        hold_bandwidth=REPLAN_HOLD_BANDWIDTH,
    )
    assert request_model(job.base).hold_bandwidth == REPLAN_HOLD_BANDWIDTH
    assert request_model(base).hold_bandwidth == HOLD_BANDWIDTH
    assert job.arcs == (10.0, 5.0) and job.controls == (-0.12, 0.12) and job.elapsed == 2.0
    assert job.final_arc_margin == pytest.approx(math.radians(3.0))
    assert not replan.filtered and replan.estimated_constants == ()
    assert replan.report()['disturbance'] == [0.0, 0.0, 0.0]
    # attempted: the next is a period later; a failure keeps the plan in force
    assert not guidance.due(103.0, state()) and guidance.due(104.0, state())
    assert not guidance.adopt(104.0, {'success': False, 'message': 'no schedule'})
    assert guidance.failures == 1 and guidance.plan[0] == 100.0
    assert guidance.planned_surfacing == 115.0
    # an adopted replan is the plan in force from its stamp
    guidance.replan(104.0, state(30.0))
    assert guidance.adopt(
        104.0, {'success': True, 'arcs': [6.0, 5.5], 'controls': [-0.1, 0.1], 't_f': 11.5}
    )
    assert guidance.planned_surfacing == 115.5 and guidance.replan(106.0, state()).elapsed == 2.0
    # none in the plan's last replan_freeze s, none at the surface, none after a what-if
    assert not guidance.due(113.0, state())
    assert not guidance.due(108.0, state(0.0))
    guidance.drop()
    assert not guidance.due(108.0, state()) and guidance.plan is None
    with pytest.raises(RuntimeError, match='no plan in force'):
        guidance.replan(108.0, state())


def test_the_horizon_and_margins_change_at_run_time_the_estimator_does_not():
    guidance = Guidance.for_model(guidance_settings('closed_loop'), make_model('paper'), NOISE)
    estimator = guidance.estimator
    guidance.start(0.0, request(), PLAN)
    assert guidance.due(1.0, state())
    guidance.configure(
        guidance_settings('closed_loop', replan_period=5.0, final_arc_margin_deg=1.0)
    )
    assert not guidance.due(4.0, state()) and guidance.due(5.0, state())
    assert guidance.estimator is estimator
    assert guidance.replan(5.0, state()).request.final_arc_margin == pytest.approx(
        math.radians(1.0)
    )


def test_closed_loop_replans_from_the_filtered_state_on_what_the_filter_learned():
    # the paper vehicle in a 4 cm/s upward current, 6 s of noisy odometry and fin feedback
    # fed as a host does: the replan starts from the filter's state, plans in the current it
    # found and on the constants that explain its disturbance
    model = make_model('paper')
    truth = model.with_current(0.0, -0.04)
    sensor = SensorModel(noise=DEFAULT_NOISE, seed=3)
    sim = TruthSimulator(truth, 0.005, sensor)
    settings = guidance_settings('closed_loop')  # paper's default: a lead of 0.5
    guidance = Guidance.for_model(settings, model, sensor.state_noise())
    guidance.start(0.0, request(), PLAN)
    sim.set_fin(-math.radians(7.0))
    for k in range(121):
        y, true = sim.measure(), sim.state.copy()
        guidance.measured(y.stamp, y.state)
        if k < 120:
            sim.advance((k + 1) / 20.0)
            guidance.fin_applied(sim.t, sim.fin)
    assert guidance.due(y.stamp, y.state)
    replan = guidance.replan(y.stamp, y.state)
    base = replan.request.base
    assert replan.filtered and np.all(replan.start != y.state)
    assert abs(replan.start[5] - true[5]) < 0.05 and abs(replan.start[1] - true[1]) < 0.02
    assert base.current[1] == pytest.approx(-0.04, abs=0.02)
    assert replan.estimated_constants and set(replan.estimated_constants) <= set(base.constants)
    # on paper the replan races the global search; with a lead it carries the filter's
    # covariance of the constants, which sets the spread of the switch time
    assert replan.request.global_search and replan.request.switch_lead == 0.5
    names, covariance = replan.request.lead_constants
    assert names == model.uncertain_constants() and np.shape(covariance) == (25, 25)
    prior = (0.2 / 12**0.5) ** 2  # a uniform draw within 10 %
    assert np.all(np.diag(covariance) > 0) and np.all(np.diag(covariance) < 1.01 * prior)
    assert np.min(np.diag(covariance)) < 0.25 * prior  # 6 s of odometry pin some down
    # a led replan plans from 0.5 s on, or from further where the host's answers came later
    assert replan.request.lookahead == 0.5
    assert not guidance.adopt(y.stamp, {'success': False}, now=y.stamp + 1.2)
    assert guidance.failures == 1 and guidance.latencies == [pytest.approx(1.2)]
    slow = guidance.replan(y.stamp + 1.0, y.state)
    assert slow.request.lookahead == pytest.approx(LATENCY_MARGIN * 1.2)
    unled = guidance_settings('closed_loop', switch_lead=0.0)
    plain = Guidance.for_model(unled, model, sensor.state_noise())
    plain.start(0.0, request(), PLAN)
    assert plain.replan(1.0, y.state).request.lookahead == 0.0  # no lead, no lookahead
    # once a replan has seen the fin nose-down (the plan's second arc), no more leads
    assert not guidance.switched
    later = guidance.replan(PLAN['arcs'][0] + 1.0, y.state)
    assert guidance.switched and later.request.switch_lead == 0.0
    guidance.start(20.0, request(), PLAN)  # a new plan: a new mission
    assert not guidance.switched


def test_the_replan_request_is_built_in_one_place():
    # the planner node and the offline loop host the Guidance: neither builds a replan itself
    package = Path(__file__).resolve().parents[1] / 'auv_bangbang'
    builders = sorted(
        str(path.relative_to(package))
        for path in package.rglob('*.py')
        if 'ReplanRequest(' in path.read_text()
    )
    assert builders == [str(Path('guidance', 'guidance.py'))], builders
    for host in (Path('ros', 'planner_node.py'), Path('guidance', 'offline.py')):
        source = (package / host).read_text()
        assert 'RecedingHorizon' not in source and 'fallback_options' not in source, host
