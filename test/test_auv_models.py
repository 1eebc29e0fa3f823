"""AUV depth-plane models: the documented behaviour of NOTES.md."""

from dataclasses import replace

from auv_bangbang.solver.integrate import DivergenceError
from auv_bangbang.solver.search import solve_bangbang
from auv_bangbang.vehicle.dynamics import hold_control, hold_pitch, is_hold
from auv_bangbang.vehicle.models import make_model
from auv_bangbang.vehicle.surfacing import (
    fin_schedule,
    max_pitch_for,
    simulate_schedule,
    surfacing_problem,
    SURFACING_SEARCH,
)
import numpy as np
import pytest


FIN7 = np.deg2rad(7.0)


def test_paper_schedule_surfaces_with_ten_degrees_pitch():
    model = make_model('paper')
    end = simulate_schedule(model, [13.8698, 8.0], [-FIN7, FIN7]).final_state
    assert abs(end[5]) < 0.05
    assert abs(np.rad2deg(end[3]) - 10.0) < 0.05
    # the printed schedule (-7, -7) does not: the second sign is a misprint
    wrong = simulate_schedule(model, [13.8698, 8.0], [-FIN7, -FIN7]).final_state
    assert abs(np.rad2deg(wrong[3]) - 10.0) > 5.0


def test_paper_model_is_stable_and_has_the_documented_cruise_speed():
    model = make_model('paper')
    assert model.cruise_speed() == pytest.approx(6.917, abs=1e-3)
    # the repaired table settles (no divergence) over a long neutral-fin run from cruise
    end = simulate_schedule(model, [60.0], [0.0], start=[6.917, 0, 0, 0, 0, 500]).final_state
    assert np.all(np.isfinite(end)) and abs(end[2]) < 0.01 and 5.0 < end[0] < 9.0


def test_literal_table_diverges_with_a_clear_error():
    with pytest.raises(DivergenceError, match='paper_literal'):
        simulate_schedule(make_model('paper_literal'), [13.8698, 8.0], [-FIN7, FIN7])


def test_remus_cruise_speed_and_buoyancy_variant():
    remus = make_model('remus100')
    assert remus.cruise_speed() == pytest.approx(1.544, abs=1e-3)
    heavy_b = remus.with_params(B=306.0)
    assert heavy_b.params['B'] == 306.0 and remus.params['B'] == 299.0


def test_surfacing_plan_on_paper_model_has_one_switch():
    result = solve_bangbang(surfacing_problem(make_model('paper')), seed=0)
    assert result.success, result.message
    assert result.n_switches == 1 and result.first_control == -1
    assert abs(result.t_f - 21.8674) < 0.05
    end = result.terminal_state
    assert abs(end[5]) < 1e-6 and abs(np.rad2deg(end[3]) - 10.0) < 1e-4
    depth = result.sample(np.linspace(0, result.t_f, 200))[:, 5]
    assert np.all(depth[:-1] > 0.0)


def test_a_deep_start_gets_arcs_long_enough_for_its_climb():
    # REMUS from 120 m climbs for 145 s: beyond the 100 s arcs of a 50 m start
    problem = surfacing_problem(make_model('remus100'), depth=120.0)
    assert problem.arc_bounds[1] == pytest.approx(240.0)
    assert surfacing_problem(make_model('remus100')).arc_bounds[1] == 100.0
    result = solve_bangbang(problem, seed=0, **SURFACING_SEARCH)
    assert result.success, result.message
    assert result.t_f == pytest.approx(148.70, abs=0.05) and result.arcs[0] > 100.0


@pytest.mark.parametrize(
    'call, words',
    [
        (lambda: make_model('submarine'), 'submarine'),
        (lambda: make_model('paper', fin_limit=-1.0), 'fin_limit'),
        (lambda: make_model('paper').with_params(mass=3.0), 'unknown parameter'),
        (lambda: surfacing_problem(make_model('paper'), depth=-5.0), 'below the surface'),
        (lambda: surfacing_problem(make_model('paper'), pitch_deg=float('nan')), 'pitch'),
        (lambda: surfacing_problem(make_model('paper'), max_pitch_deg=8.0), 'within the pitch'),
        (lambda: surfacing_problem(make_model('paper'), max_pitch_deg=0.0), 'pitch bound'),
        (lambda: hold_control(float('nan')), 'hold pitch'),
        (lambda: max_pitch_for('remus100', 95.0), 'pitch bound'),
        (lambda: max_pitch_for('remus100', float('nan')), 'pitch bound'),
    ],
)
def test_bad_model_input_raises(call, words):
    with pytest.raises(ValueError, match=words):
        call()


def test_remus100_plans_within_30_deg_unless_told_otherwise():
    # the model's default (None, or a negative ROS parameter); 0: no bound
    assert max_pitch_for('remus100') == max_pitch_for('remus100', -1.0) == 30.0
    assert max_pitch_for('paper') is None and max_pitch_for('remus100', 0.0) is None
    assert max_pitch_for('paper', 25.0) == 25.0


@pytest.fixture(scope='module')
def remus_pitch_bounded():
    """Solve the planner's search for REMUS 100 from 50 m with |theta| <= 30 deg."""
    problem = surfacing_problem(make_model('remus100'), max_pitch_deg=30.0)
    return solve_bangbang(problem, seed=0, **SURFACING_SEARCH)


def test_a_pitch_bound_rides_a_hold_arc_near_the_continuous_fin_optimum(remus_pitch_bounded):
    result = remus_pitch_bounded
    assert result.success, result.message
    # a continuous-fin direct method (CasADi + IPOPT, 600 RK4 intervals) needs 71.60 s
    assert 71.60 <= result.t_f <= 71.60 * 1.005
    assert is_hold(result.controls[0]) and result.controls[-1] == pytest.approx(FIN7)
    assert hold_pitch(result.controls[0]) == pytest.approx(np.deg2rad(30.0))
    times = np.linspace(0.0, result.t_f, 4001)
    states = result.sample(times)  # DOP853, the accurate trajectory
    assert np.rad2deg(states[:, 3]).max() <= 30.0 + 1e-3
    assert abs(result.terminal_state[5]) < 1e-4
    assert np.rad2deg(result.terminal_state[3]) == pytest.approx(10.0, abs=1e-3)
    model = make_model('remus100')
    on_hold = times < result.switch_times[0]
    fins = model.applied_fin(states[on_hold], result.controls[0])
    assert np.all(np.abs(fins) <= FIN7 + 1e-12)
    assert fins[0] == pytest.approx(-FIN7)  # the law starts as the nose-up bang
    # riding the bound: the fin that holds 30 deg (IPOPT's continuous fin there: -5.3 deg)
    riding = (times > 20.0) & (times < 50.0)
    ride = np.rad2deg(model.applied_fin(states[riding], result.controls[0]))
    assert np.all(np.abs(ride + 5.32) < 0.1)
    assert np.all(np.abs(np.rad2deg(states[riding, 3]) - 30.0) < 1e-3)


def test_the_fin_schedule_of_a_hold_arc_is_dense_steps_of_its_law(remus_pitch_bounded):
    result = remus_pitch_bounded
    model = make_model('remus100')
    times, fins = fin_schedule(model.dynamics, result.trajectory, result.controls, spacing=0.02)
    switch = result.switch_times[0]
    hold = times < switch
    assert times[0] == 0.0 and np.all(np.diff(times) > 0) and np.all(np.diff(times) <= 0.02)
    assert times[-1] == pytest.approx(switch) and fins[-1] == pytest.approx(FIN7)  # one bang step
    assert np.all(np.abs(fins) <= FIN7 + 1e-12) and len(np.unique(np.round(fins[hold], 6))) > 100
    # replayed as steps the schedule flies the plan: over the first 10 s (bang, braking, riding)
    # within 1e-4; REMUS is open-loop unstable, so a replay drifts off later (0.3 m by 30 s):
    # the hold arc is flown by feedback on the pitch, the schedule is the feedforward
    first = times < 10.0
    arcs = np.diff(np.append(times[first], 10.0))
    replayed = simulate_schedule(model, arcs, fins[first]).final_state
    np.testing.assert_allclose(replayed, result.sample([10.0])[0], atol=1e-4)


def test_on_the_bound_the_hold_law_is_the_fin_that_keeps_the_pitch(remus_pitch_bounded):
    model = make_model('remus100')
    bound = np.deg2rad(30.0)
    state = remus_pitch_bounded.sample([30.0])  # riding the bound
    state[0, 2], state[0, 3] = 0.0, bound  # exactly on it
    fin = model.applied_fin(state, hold_control(bound))[0]
    assert abs(fin) < model.fin_limit
    assert model.dynamics(state, fin)[0, 2] == pytest.approx(0.0, abs=1e-12)
    above, below = state.copy(), state.copy()
    above[0, 3] += np.deg2rad(2.0)
    below[0, 3] -= np.deg2rad(2.0)
    assert model.dynamics(above, hold_control(bound))[0, 2] < 0.0  # pushed back to the bound
    assert model.dynamics(below, hold_control(bound))[0, 2] > 0.0
    assert model.applied_fin(state, 0.05)[0] == 0.05  # a fin applies itself


def test_a_lower_hold_bandwidth_enters_the_bound_more_gently(remus_pitch_bounded):
    # a replan's start a little off the bound (0.2 deg over, 0.5 deg/s away): the first plan's
    # law answers with a swing of degrees of fin, a gentler one with less; on the bound both
    # are the fin that keeps the pitch there
    bound = np.deg2rad(30.0)
    model = make_model('remus100')
    gentle = replace(model, hold_bandwidth=0.7, dynamics=None)
    on = remus_pitch_bounded.sample([30.0])
    on[0, 2], on[0, 3] = 0.0, bound
    off = on.copy()
    off[0, 2], off[0, 3] = np.deg2rad(0.5), bound + np.deg2rad(0.2)
    keep = model.applied_fin(on, hold_control(bound))[0]
    assert gentle.applied_fin(on, hold_control(bound))[0] == pytest.approx(keep, abs=1e-12)
    swing = abs(model.applied_fin(off, hold_control(bound))[0] - keep)
    gentle_swing = abs(gentle.applied_fin(off, hold_control(bound))[0] - keep)
    assert np.degrees(swing) > 1.0 and gentle_swing < swing / 2.5
    with pytest.raises(ValueError, match='hold_bandwidth'):
        replace(model, hold_bandwidth=0.0, dynamics=None)
