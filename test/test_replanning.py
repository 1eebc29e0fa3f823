"""Warm-started replanning of a surfacing plan from the live state (no ROS)."""

import math

from auv_bangbang.guidance.planning import (
    PLANNER_SEARCH,
    PlanWorker,
    ReplanRequest,
    SurfacingRequest,
)
from auv_bangbang.guidance.receding_horizon import RecedingHorizon
from auv_bangbang.guidance.replanning import replan_surfacing, shift_schedule
from auv_bangbang.solver.search import solve_bangbang, SolverOptions
from auv_bangbang.vehicle.dynamics import is_hold
from auv_bangbang.vehicle.models import make_model
from auv_bangbang.vehicle.surfacing import simulate_schedule, surfacing_problem
import numpy as np
import pytest


@pytest.fixture(scope='module')
def paper_plan():
    model = make_model('paper')
    plan = solve_bangbang(
        surfacing_problem(model), options=SolverOptions(**PLANNER_SEARCH), seed=0
    )
    assert plan.success and plan.t_f == pytest.approx(21.8674, abs=1e-3)
    return model, plan


@pytest.mark.parametrize('name', ['paper', 'remus100'])
def test_the_newton_correction_lands_where_slsqp_at_the_accurate_step_does(name):
    from auv_bangbang.solver.integrate import DivergenceError
    from auv_bangbang.solver.sqp import correct_arcs, refine_arcs
    from auv_bangbang.solver.trajectory import simulate_arcs_fixed

    model = make_model(name)
    plan = solve_bangbang(
        surfacing_problem(model), options=SolverOptions(**PLANNER_SEARCH), seed=0
    )
    # a drifted state, the rest of the plan refined at 8x the accurate step
    state = plan.sample([5.0])[0] + np.array([0.0, 0.0, 0.0, math.radians(0.5), 0.0, 0.1])
    problem = surfacing_problem(model, start=state)
    coarse_step = 8 * problem.accurate_step
    arcs, controls = shift_schedule(plan.arcs, plan.controls, 5.0)
    coarse = refine_arcs(problem, controls, arcs, steps=(coarse_step,))
    tol = 1e-3 * problem.terminal_tolerance
    corrected = correct_arcs(problem, controls, coarse.x, problem.accurate_step, coarse_step, tol)
    accurate = refine_arcs(problem, controls, coarse.x, steps=(problem.accurate_step,))
    assert corrected.success and corrected.terminal_error <= tol
    assert corrected.nfev <= coarse.x.size + 1 + 4  # one Jacobian, a few corrections
    assert corrected.t_f == pytest.approx(accurate.t_f, abs=1e-6)
    assert corrected.x == pytest.approx(accurate.x, abs=1e-5)
    # the check a replan passes: RK4 at half the step, every step kept
    traj = simulate_arcs_fixed(problem, corrected.x, controls, problem.accurate_step / 2)
    assert traj.final_time == pytest.approx(corrected.t_f)
    assert problem.terminal_error(traj.final_state) <= problem.terminal_tolerance
    np.testing.assert_allclose(traj.sample(traj.times[::50]), traj.states[::50], atol=1e-12)
    wild = surfacing_problem(model, start=state * np.array([1, 1, 1e9, 1, 1, 1]))
    with pytest.raises(DivergenceError):
        simulate_arcs_fixed(wild, corrected.x, controls, 0.01)


def test_shift_schedule_drops_flown_arcs_and_shortens_the_current_one():
    arcs, fins = shift_schedule([2.0, 3.0, 1.0], [-1.0, 1.0, -1.0], 2.5)
    np.testing.assert_allclose(arcs, [2.5, 1.0])
    np.testing.assert_array_equal(fins, [1.0, -1.0])
    arcs, fins = shift_schedule([2.0, 3.0], [-1.0, 1.0], 0.0)
    np.testing.assert_allclose(arcs, [2.0, 3.0])
    assert shift_schedule([2.0, 3.0], [-1.0, 1.0], 7.0)[0].size == 0
    with pytest.raises(ValueError, match='elapsed'):
        shift_schedule([1.0], [1.0], math.nan)


@pytest.mark.parametrize('elapsed', [2.0, 10.0, 17.0])
def test_replanning_on_the_plan_gives_the_rest_of_the_plan(paper_plan, elapsed):
    model, plan = paper_plan
    state = plan.sample([elapsed])[0]
    replan = replan_surfacing(model, state, plan.arcs, plan.controls, elapsed)
    assert replan.success and replan.method == 'warm', replan.message
    assert replan.t_f == pytest.approx(plan.t_f - elapsed, abs=1e-6)
    n_left = len(replan.arcs)
    ends = np.cumsum(plan.arcs)[-n_left:]  # the plan's remaining arc ends
    np.testing.assert_allclose(np.cumsum(replan.arcs) + elapsed, ends, atol=1e-6)
    assert replan.terminal_error <= 1e-6


def test_a_drifted_vehicle_gets_a_new_time_optimal_schedule(paper_plan):
    model, plan = paper_plan
    state = plan.sample([5.0])[0]
    state[3] += math.radians(0.3)  # 0.3 deg more nose-up, 5 cm deeper
    state[5] += 0.05
    replan = replan_surfacing(model, state, plan.arcs, plan.controls, 5.0)
    assert replan.success and replan.method == 'warm'
    assert list(replan.controls) == list(plan.controls)  # same structure, new switch
    # the same schedule from this state, flown to its end, reaches the nest: that is what it means
    problem = surfacing_problem(model, start=state)
    traj = replan.trajectory
    assert problem.terminal_error(traj.final_state) <= 1e-6
    assert abs(replan.t_f - (plan.t_f - 5.0)) < 0.2  # a small change for a small drift


def test_an_unreachable_nest_fails_with_a_reason_or_falls_back(paper_plan):
    model, plan = paper_plan
    state = plan.sample([18.0])[0]  # on the last arc, fin already at its nose-down limit
    state[3] += math.radians(0.3)
    replan = replan_surfacing(model, state, plan.arcs, plan.controls, 18.0)
    assert not replan.success and replan.method == 'none' and 'no replan' in replan.message
    assert not np.isfinite(replan.t_f)
    searched = replan_surfacing(
        model, state, plan.arcs, plan.controls, 18.0, fallback_options=PLANNER_SEARCH
    )
    assert searched.method in ('global', 'none')
    assert searched.success == (searched.method == 'global')
    assert 'global search' in searched.message


def test_an_out_of_reach_pitch_is_replanned_to_the_nearest_reachable_one(paper_plan):
    model, plan = paper_plan
    late = plan.arcs[0] + 1.0  # the nose-up arc flown 1 s too long: 37 deg at 19 m
    state = simulate_schedule(model, [late], plan.controls[:1]).final_state
    missed = replan_surfacing(model, state, plan.arcs, plan.controls, late)
    assert not missed.success and missed.method == 'none'
    replan = replan_surfacing(model, state, plan.arcs, plan.controls, late, pitch_relax_deg=8.0)
    assert replan.success and replan.method == 'relaxed'
    assert 10.0 < replan.pitch_deg <= 18.0 and 'out of reach' in replan.message
    # the schedule really arrives at the surface at the pitch it says
    problem = surfacing_problem(model, start=state, pitch_deg=replan.pitch_deg)
    assert problem.terminal_error(replan.trajectory.final_state) <= 1e-6
    assert math.degrees(replan.trajectory.final_state[3]) == pytest.approx(replan.pitch_deg)
    # and no nearer pitch of the ladder below it is reachable from there
    nearer = replan_surfacing(
        model, state, plan.arcs, plan.controls, late, pitch_deg=replan.pitch_deg - 1.0
    )
    assert not nearer.success
    with pytest.raises(ValueError, match='pitch_relax_deg'):
        replan_surfacing(model, state, plan.arcs, plan.controls, late, pitch_relax_deg=-1.0)


def test_receding_horizon_replans_on_period_until_the_freeze():
    horizon = RecedingHorizon(period=2.0, freeze=3.0)
    assert not horizon.due(5.0, 30.0)  # no plan in force
    horizon.adopt(10.0, [4.0, 6.0], [-0.1, 0.1], 10.0)
    assert not horizon.due(11.9, 30.0)  # too soon
    assert horizon.due(12.0, 30.0) and horizon.elapsed(12.0) == pytest.approx(2.0)
    assert not horizon.due(12.0, 0.0)  # at the surface
    horizon.attempted(12.0)  # a failed attempt: the plan stays, the next one waits a period
    assert horizon.plan[0] == 10.0 and not horizon.due(13.0, 30.0) and horizon.due(14.0, 30.0)
    assert not horizon.due(17.5, 30.0)  # 2.5 s of the plan left: frozen
    horizon.period = 0.0
    assert not horizon.due(14.0, 30.0)  # off
    horizon.period = 2.0
    horizon.drop()
    assert not horizon.due(14.0, 30.0)
    with pytest.raises(ValueError, match='period'):
        RecedingHorizon(period=math.nan)


def test_the_worker_process_replans_like_the_core(paper_plan):
    model, plan = paper_plan
    state = plan.sample([5.0])[0]
    state[3] += math.radians(0.3)
    direct = replan_surfacing(model, state, plan.arcs, plan.controls, 5.0)
    base = SurfacingRequest(
        model='paper',
        constants=(),
        fin_limit=model.fin_limit,
        start=tuple(state),
        pitch_deg=10.0,
        options=dict(PLANNER_SEARCH),
    )
    worker = PlanWorker()
    try:
        answer = worker.solve(
            ReplanRequest(base, tuple(plan.arcs), tuple(plan.controls), 5.0), timeout=120.0
        )
    finally:
        worker.shutdown()
    assert answer['success'] and answer['method'] == 'warm'
    assert answer['t_f'] == pytest.approx(direct.t_f, abs=1e-9)
    assert answer['times'][-1] == pytest.approx(direct.t_f) and len(answer['states']) > 100
    np.testing.assert_allclose(answer['states'][-1][5], 0.0, atol=1e-5)


def test_a_final_arc_margin_leaves_fin_authority_on_the_last_arc(paper_plan):
    model, plan = paper_plan
    state = plan.sample([10.0])[0]
    margin = math.radians(0.5)
    full = replan_surfacing(model, state, plan.arcs, plan.controls, 10.0)
    inside = replan_surfacing(
        model, state, plan.arcs, plan.controls, 10.0, final_arc_margin=margin
    )
    assert inside.success and inside.method == 'warm'
    assert abs(inside.controls[-1]) == pytest.approx(model.fin_limit - margin)
    assert np.all(np.abs(inside.controls[:-1]) == pytest.approx(model.fin_limit))
    assert inside.terminal_error <= 1e-6
    assert inside.t_f > full.t_f  # authority kept costs time
    # on the last arc, where the margin leaves no schedule to the nest, the fin in reserve is
    # used: the replan keeps the whole fin rather than fail
    late = plan.sample([18.0])[0]
    reserve = replan_surfacing(
        model, late, plan.arcs, plan.controls, 18.0, final_arc_margin=math.radians(2.0)
    )
    assert reserve.success and reserve.method == 'warm' and reserve.arcs.size == 1
    assert abs(reserve.controls[-1]) == pytest.approx(model.fin_limit, abs=1e-7)
    assert reserve.t_f == pytest.approx(plan.t_f - 18.0, abs=1e-6)
    with pytest.raises(ValueError, match='final_arc_margin'):
        replan_surfacing(model, state, plan.arcs, plan.controls, 10.0, final_arc_margin=1.0)


def test_a_lone_last_arc_moves_its_level_instead_of_adding_a_pulse():
    # REMUS 2 s before the nest, on its last arc (replanned 3 deg inside the fin limit),
    # pitching down 1 deg/s faster than the plan flown at the whole fin: one arc cannot meet both
    # the depth and the pitch at its level.  The replan moves the arc's level rather than add a
    # pulse of the other fin, from inside the margin or from the whole fin alike
    from auv_bangbang.guidance.replanning import final_arc_level

    model = make_model('remus100')
    plan = solve_bangbang(
        surfacing_problem(model, max_pitch_deg=30.0),
        options=SolverOptions(**PLANNER_SEARCH),
        seed=0,
    )
    margin = math.radians(3.0)
    controls = plan.controls.copy()
    controls[-1] = np.sign(controls[-1]) * (model.fin_limit - margin)
    elapsed = plan.t_f - 2.0
    state = plan.sample([elapsed])[0]
    state[2] -= math.radians(1.0)
    level = replan_surfacing(
        model, state, plan.arcs, controls, elapsed, final_arc_margin=margin, max_pitch_deg=30.0
    )
    assert level.success and level.method == 'warm' and level.arcs.size == 1
    assert model.fin_limit - margin < level.controls[0] <= model.fin_limit  # more fin, same side
    assert level.terminal_error <= 1e-4
    end = level.trajectory.final_state
    assert end[5] == pytest.approx(0.0, abs=1e-4)
    assert math.degrees(end[3]) == pytest.approx(10.0, abs=0.01)
    whole = replan_surfacing(
        model, state, plan.arcs, plan.controls, elapsed, max_pitch_deg=30.0
    )
    assert whole.success and whole.method == 'warm' and whole.arcs.size == 1
    assert whole.controls[0] < model.fin_limit  # less fin than the whole: the same level
    assert whole.controls[0] == pytest.approx(level.controls[0], abs=1e-4)
    # the solve itself: within the fin limit, or no answer
    problem = surfacing_problem(model, start=state, max_pitch_deg=30.0)
    duration, fin, nfev = final_arc_level(problem, 2.0, controls[-1])
    assert fin == pytest.approx(level.controls[0]) and duration == pytest.approx(level.t_f)
    assert 0 < nfev <= 3 * 8 + 1
    state[2] += math.radians(20.0)  # far beyond what the whole fin can correct
    problem = surfacing_problem(model, start=state, max_pitch_deg=30.0)
    assert final_arc_level(problem, 2.0, controls[-1])[0] is None


def test_a_paper_replan_after_the_switch_keeps_a_level_against_a_slightly_faster_pulse(
    paper_plan, monkeypatch
):
    # 0.6 s after the switch, pitched 1 deg below the plan: the lone nose-down arc meets the
    # target at a level below the fin limit; the global search's plan holds the whole fin after
    # a 0.19 s nose-up pulse and arrives 0.17 s earlier, less than planning.LEVEL_GAIN
    from auv_bangbang.guidance import planning

    model, plan = paper_plan
    elapsed = 14.5
    state = plan.sample([elapsed])[0]
    state[3] -= math.radians(1.0)
    request = ReplanRequest(
        _paper_request(state), tuple(plan.arcs), tuple(plan.controls), elapsed, global_search=True
    )
    level = planning.solve_replan(request)
    assert level['success'] and level['method'] == 'warm' and len(level['arcs']) == 1
    assert 0 < level['controls'][0] < model.fin_limit - math.radians(0.2)  # 6.6 deg
    assert level['states'][-1][5] == pytest.approx(0.0, abs=1e-4)
    assert math.degrees(level['states'][-1][3]) == pytest.approx(10.0, abs=0.01)
    gain = planning.LEVEL_GAIN
    monkeypatch.setattr(planning, 'LEVEL_GAIN', 0.0)
    pulse = planning.solve_replan(request)
    assert pulse['success'] and pulse['method'] == 'global'
    assert pulse['controls'][0] < 0 < pulse['controls'][1]  # a nose-up pulse, then the limit
    assert level['t_f'] - gain < pulse['t_f'] < level['t_f'] - planning.GLOBAL_GAIN


def test_a_long_lone_arc_keeps_its_whole_fin_and_ends_on_a_pulse(monkeypatch):
    # Fossen's pitch-stable REMUS with 10 % more fin lift climbs steeper than 10 deg on the
    # nose-up limit: the lone arc's level trimmed to arrive at 10 deg flies the whole climb
    # slower, where holding the limit and pitching down at the end (the last arc inside the
    # margin) arrives 27 s earlier
    from auv_bangbang.guidance import replanning

    model = make_model('fossen_remus100').with_constants(('CL_delta_s*1.1',))
    start = model.start.copy()
    start[5] = 50.0
    margin, lone = math.radians(3.0), ([200.0], [-model.fin_limit])
    pulse = replan_surfacing(model, start, *lone, 0.0, final_arc_margin=margin, arc_upper=300.0)
    assert pulse.success and pulse.method == 'warm' and pulse.arcs.size == 2
    assert pulse.controls[0] == pytest.approx(-model.fin_limit)
    assert pulse.controls[1] == pytest.approx(model.fin_limit - margin)
    assert math.degrees(pulse.trajectory.final_state[3]) == pytest.approx(10.0, abs=0.01)
    monkeypatch.setattr(replanning, 'LEVEL_SLACK', math.inf)  # the level, whatever it costs
    level = replan_surfacing(model, start, *lone, 0.0, final_arc_margin=margin, arc_upper=300.0)
    assert level.success and level.arcs.size == 1
    assert -model.fin_limit < level.controls[0] < 0.0
    assert level.t_f > pulse.t_f + 20.0  # 206.7 s against 179.9 s


def test_a_pitch_bounded_plan_is_replanned_on_its_hold_arc():
    model = make_model('remus100')
    problem = surfacing_problem(model, max_pitch_deg=30.0)
    plan = solve_bangbang(problem, options=SolverOptions(**PLANNER_SEARCH), seed=0)
    assert plan.success and is_hold(plan.controls[0])
    for elapsed in (10.0, 40.0):
        state = plan.sample([elapsed])[0]
        on_plan = replan_surfacing(
            model, state, plan.arcs, plan.controls, elapsed, max_pitch_deg=30.0
        )
        assert on_plan.method == 'warm' and is_hold(on_plan.controls[0])
        assert on_plan.t_f == pytest.approx(plan.t_f - elapsed, abs=1e-6)
        state[3] += math.radians(0.3)  # drifted above the bound, and 5 cm deeper
        state[5] += 0.05
        drifted = replan_surfacing(
            model, state, plan.arcs, plan.controls, elapsed, max_pitch_deg=30.0
        )
        assert drifted.success and drifted.method == 'warm' and is_hold(drifted.controls[0])
        assert 0.0 < drifted.t_f - on_plan.t_f < 0.2
        pitch = np.degrees(drifted.trajectory.sample(np.linspace(0, drifted.t_f, 2001))[:, 3])
        assert pitch.max() <= math.degrees(state[3]) + 1e-6  # back to the bound, not above
        assert abs(pitch[-1] - 10.0) < 1e-3


def test_a_replan_riding_the_pitch_bound_may_settle_onto_it(monkeypatch):
    # on the hold arc the filtered pitch sits on the bound with a measured rate: the hold law
    # settles from there, a little above the bound on the way, and with no band the replan
    # finds no plan at all
    import auv_bangbang.vehicle.surfacing as surfacing

    model = make_model('remus100')
    plan = solve_bangbang(
        surfacing_problem(model, max_pitch_deg=30.0),
        options=SolverOptions(**PLANNER_SEARCH),
        seed=0,
    )
    state = plan.sample([40.0])[0]
    state[3] = math.radians(29.97)
    state[2] += math.radians(0.3)  # pitching up at 0.3 deg/s more than the plan
    riding = replan_surfacing(model, state, plan.arcs, plan.controls, 40.0, max_pitch_deg=30.0)
    assert riding.success and riding.method == 'warm' and is_hold(riding.controls[0])
    pitch = np.degrees(riding.trajectory.sample(np.linspace(0, riding.t_f, 2001))[:, 3])
    assert 30.0 < pitch.max() <= 30.0 + surfacing.HOLD_START_BAND_DEG
    assert abs(pitch[-1] - 10.0) < 1e-3
    monkeypatch.setattr(surfacing, 'HOLD_START_BAND_DEG', 0.0)
    strict = replan_surfacing(model, state, plan.arcs, plan.controls, 40.0, max_pitch_deg=30.0)
    assert not strict.success


def _paper_request(start, constants=()):
    return SurfacingRequest(
        model='paper',
        constants=constants,
        fin_limit=math.radians(7.0),
        start=tuple(float(v) for v in start),
        pitch_deg=10.0,
        options=dict(PLANNER_SEARCH),
    )


def test_the_first_switchs_gradient_is_the_resolved_plans(paper_plan):
    from auv_bangbang.guidance.planning import solve_surfacing
    from auv_bangbang.guidance.switch_lead import first_switch_gradient
    from auv_bangbang.guidance.kalman import perturbed_models

    model, plan = paper_plan
    names = ('c3', 'c7', 'a3')
    gradient = first_switch_gradient(
        model, model.start, plan.arcs, plan.controls, perturbed_models(model, names)
    )
    h = 2e-3
    for name, value in zip(names, gradient):
        arcs = [
            solve_surfacing(_paper_request(model.start, constants=(f'{name}*{1 + s * h!r}',)))[
                'arcs'
            ][0]
            for s in (1, -1)
        ]
        assert value == pytest.approx((arcs[0] - arcs[1]) / (2 * h), rel=0.03)
    # the drag moment decides the switch: 1 % of c3 moves it by more than half a second
    assert gradient[0] < -50 and abs(gradient[1]) < 10


def test_a_switch_lead_plans_the_first_switch_a_standard_deviation_earlier(paper_plan):
    from auv_bangbang.guidance.planning import solve_replan
    from auv_bangbang.guidance.switch_lead import first_switch_gradient, switch_lead_request
    from auv_bangbang.guidance.kalman import perturbed_models

    model, plan = paper_plan
    names = model.uncertain_constants()
    covariance = np.eye(len(names)) * 0.01**2  # 1 % on each constant
    state = plan.sample([2.0])[0]
    base = _paper_request(state)
    request = ReplanRequest(base, tuple(plan.arcs), tuple(plan.controls), 2.0)
    plain = solve_replan(request)
    assert plain['success'] and plain['method'] == 'warm'
    gradient = first_switch_gradient(
        model, state, plain['arcs'], plain['controls'], perturbed_models(model, names)
    )
    sigma = math.sqrt(gradient @ covariance @ gradient)
    assert 0.3 < sigma < 2.0
    lead = (names, tuple(map(tuple, covariance)))
    led = solve_replan(
        ReplanRequest(
            base, tuple(plan.arcs), tuple(plan.controls), 2.0, switch_lead=1.0,
            lead_constants=lead,
        )
    )
    assert led['success'] and led['method'] == 'lead'
    assert led['arcs'][0] == pytest.approx(plain['arcs'][0] - sigma, abs=0.15 * sigma)
    # it is the plan of a vehicle the covariance allows: on the nominal model it misses
    assert led['t_f'] != pytest.approx(plain['t_f'], abs=1e-3)
    # nothing to lead: a plan that does not begin nose-up, no covariance
    assert switch_lead_request(request, dict(plain, controls=plain['controls'][::-1])) is None
    assert switch_lead_request(request, plain) is None


def test_a_replan_with_the_global_search_leaves_a_structure_the_warm_start_cannot(paper_plan):
    from auv_bangbang.guidance.planning import solve_replan

    model, plan = paper_plan
    lim = model.fin_limit
    # the fin switched nose-down 1 s before the optimum's switch; 0.3 s later a replan
    early = plan.arcs[0] - 1.0
    state = simulate_schedule(model, [early, 0.3], [-lim, lim]).final_state
    base = _paper_request(state)
    # the plan in force: the rest of the nose-down arc, then a short nose-up pulse at the end
    arcs, controls = (plan.arcs[1] + 0.7, 0.3), (lim, -lim)
    warm = solve_replan(ReplanRequest(base, arcs, controls, 0.0))
    raced = solve_replan(ReplanRequest(base, arcs, controls, 0.0, global_search=True))
    assert warm['success'] and warm['method'] == 'warm' and warm['controls'][0] > 0
    assert raced['success'] and raced['method'] == 'global' and raced['controls'][0] < 0
    assert raced['t_f'] < warm['t_f'] - 0.1


def test_a_replan_looked_ahead_flies_the_plan_in_force_first(paper_plan):
    from auv_bangbang.guidance.lookahead import lookahead_prefix
    from auv_bangbang.guidance.planning import solve_replan

    model, plan = paper_plan
    lim = model.fin_limit
    arcs, controls = tuple(plan.arcs), tuple(plan.controls)
    # the stretch of the plan in force: 0.2 s before its switch, 0.5 s on
    ahead_arcs, ahead_controls = lookahead_prefix(arcs, controls, arcs[0] - 0.2, 0.5)
    np.testing.assert_allclose(ahead_arcs, [0.2, 0.3], atol=1e-12)
    np.testing.assert_array_equal(ahead_controls, [-lim, lim])
    assert lookahead_prefix(arcs, controls, plan.t_f - 0.3, 0.5)[0].size == 0
    # 0.2 s before the switch, a vehicle 0.3 m deeper and 0.3 deg less steep than the plan: it
    # should switch later
    elapsed = arcs[0] - 0.2
    state = plan.sample([elapsed])[0] + np.array([0, 0, 0, math.radians(-0.3), 0, 0.3])
    base = _paper_request(state)
    plain = solve_replan(ReplanRequest(base, arcs, controls, elapsed))
    looked = solve_replan(ReplanRequest(base, arcs, controls, elapsed, lookahead=0.5))
    assert plain['success'] and looked['success'] and looked['lookahead'] == pytest.approx(0.5)
    assert 'lookahead' not in plain
    # from the measured state the switch moves 0.1 s later; looked ahead, it stays where the
    # plan in force has it, 0.2 s on, and the plan meets the target from there
    assert plain['switch_times'][0] == pytest.approx(0.31, abs=0.02)
    assert looked['switch_times'][0] == pytest.approx(0.2, abs=1e-9)
    assert looked['controls'][:2] == [-lim, lim]
    final = simulate_schedule(model, looked['arcs'], looked['controls'], start=state).final_state
    assert final[5] == pytest.approx(0.0, abs=1e-3)
    assert math.degrees(final[3]) == pytest.approx(10.0, abs=1e-2)
    # the samples begin at the measured state, the fin schedule with the plan in force's fin
    np.testing.assert_allclose(looked['states'][0], state, atol=1e-12)
    assert looked['fins'][0] == -lim and looked['fin_times'][1] == pytest.approx(0.2, abs=1e-9)
    # one that should switch sooner than the stretch allows gets no plan: the plan in force,
    # whose switch comes first, stays
    state = plan.sample([elapsed])[0] + np.array([0, 0, 0, math.radians(0.3), 0, -0.3])
    base = _paper_request(state)
    assert solve_replan(ReplanRequest(base, arcs, controls, elapsed))['success']
    assert not solve_replan(ReplanRequest(base, arcs, controls, elapsed, lookahead=0.5))['success']
