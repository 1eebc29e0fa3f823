"""Multiple-shooting polish of arc durations on the open-loop unstable REMUS 100."""

from dataclasses import fields
import json
import time

from auv_bangbang.solver.benchmarks import KNOWN_OPTIMA, make_problem
from auv_bangbang.solver.integrate import propagate_segments, rk4_steps
from auv_bangbang.solver.problem import BangBangProblem
from auv_bangbang.solver.search import _shooting_polish, solve_bangbang, SolverOptions
from auv_bangbang.solver.shooting import correct_final_arcs, insert_pulse, refine_multiple_shooting
from auv_bangbang.solver.structure import verify_arcs
from auv_bangbang.vehicle.models import make_model
from auv_bangbang.vehicle.surfacing import surfacing_problem, SURFACING_SEARCH
import numpy as np
import pytest


#: A schedule single shooting converged to (SLSQP from the full search's swarm): -7, +7, -7,
#: +7 deg.  Its basin holds the continuous-fin optimum's 56.11 s (CasADi + IPOPT).
REMUS_STALLED = (5.312, 0.515, 50.973, 1.211)


@pytest.fixture(scope='module')
def remus():
    return surfacing_problem(make_model('remus100'))


def test_segments_are_independent_rk4_runs(remus):
    dynamics = remus.dynamics
    starts = np.array([remus.x0, remus.x0 + 0.01])
    ends = propagate_segments(dynamics, starts, [1.0, 2.0], [-0.12, 0.05], [100, 400])
    assert ends[0] == pytest.approx(rk4_steps(dynamics, starts[0], -0.12, 0.01, 100)[-1])
    assert ends[1] == pytest.approx(rk4_steps(dynamics, starts[1], 0.05, 0.005, 400)[-1])
    with pytest.raises(ValueError, match='one duration'):
        propagate_segments(dynamics, starts, [1.0], [0.0, 0.0], [1, 1])


def test_multiple_shooting_reaches_the_optimum_single_shooting_stalls_short_of(remus):
    controls = remus.controls(3, -1)
    shot = refine_multiple_shooting(remus, controls, np.array(REMUS_STALLED), segment=5.0)
    assert shot.success and shot.max_defect < 1e-8
    # within 0.1 % of the continuous-fin optimum, and not below it
    assert 56.11 <= shot.t_f <= 56.11 * 1.001
    # the schedule is flown from the start: its last arcs are corrected so that the adaptive
    # integrator's trajectory reaches the nest too, at the cost of well under a millisecond...
    fixed = correct_final_arcs(remus, controls, shot.x)
    assert fixed is not None and fixed[:2] == pytest.approx(shot.x[:2], abs=0)
    _, err, path_ok = verify_arcs(remus, fixed, controls)
    assert err <= remus.terminal_tolerance and path_ok
    assert np.sum(fixed) == pytest.approx(shot.t_f, abs=0.01)
    # ... while single shooting from the same start point stops seconds later, on a
    # schedule whose pitch 30 s on hinges on 1e-4 s of the second arc
    _, err, _ = verify_arcs(remus, np.array(REMUS_STALLED), controls)
    assert err > remus.terminal_tolerance


def test_the_polish_keeps_an_answer_it_cannot_improve(remus):
    one_switch = np.array([59.5416, 4.0536])
    controls = remus.controls(1, -1)
    options = SolverOptions(shooting_polish='polish')
    arcs, kept, report = _shooting_polish(remus, one_switch, controls, options)
    assert not report['used'] and arcs is one_switch and kept is controls
    assert report['t_f_shooting'] == pytest.approx(63.5952, abs=1e-3)
    stalled = np.array(REMUS_STALLED)
    arcs, _, report = _shooting_polish(remus, stalled, remus.controls(3, -1), options)
    assert report['used'] and not report['pulse']
    assert 56.11 <= np.sum(arcs) <= 56.11 * 1.001


def test_the_pulse_search_stops_at_its_deadline(remus):
    one_switch = np.array([59.5416, 4.0536])
    controls = remus.controls(1, -1)
    found = insert_pulse(remus, controls, one_switch, segment=5.0, deadline=time.perf_counter())
    assert found.stopped and found.tried == 0 and not found.success
    # the polish of the answer as it is still runs; the report says the pulses were cut short
    options = SolverOptions(shooting_polish='pulse')
    past = time.perf_counter() - 1.0
    arcs, _, report = _shooting_polish(remus, one_switch, controls, options, deadline=past)
    assert report['pulse_stopped'] and not report['used'] and arcs is one_switch
    assert report['t_f_shooting'] == pytest.approx(63.5952, abs=1e-3)


def test_the_full_search_reaches_the_parked_pitch_optimum_by_inserting_a_pulse(remus):
    # the full search's own answer is a 61.17 s schedule; a +7 deg pulse inserted early in its
    # nose-up arc and polished parks the pitch near 40 deg: within 0.5 % of 56.11 s
    result = solve_bangbang(remus, seed=1)
    assert result.success, result.message
    assert result.shooting['used'] and result.shooting['pulse']
    assert result.shooting['t_f_before'] == pytest.approx(61.174, abs=1e-3)
    assert 56.11 <= result.t_f <= 56.11 * 1.005
    assert result.terminal_error <= remus.terminal_tolerance
    assert list(np.sign(result.controls)) == [-1, 1, -1, 1]  # fin -7, +7, -7, +7 deg
    report = result.to_dict()['shooting']  # plain JSON: no inf or NaN
    assert report['used'] and json.loads(json.dumps(report, allow_nan=False)) == report
    # the polish's integrations are counted (trajectories' worth of segments)
    searched = sum(s['nfev'] for s in result.structures)
    assert result.shooting['nfev'] > 0 and result.nfev >= searched + result.shooting['nfev']
    # the planner's search stays without it (seconds on this model): its one-switch plan
    fast = solve_bangbang(remus, seed=0, options=SolverOptions(**SURFACING_SEARCH))
    assert fast.shooting is None and fast.t_f == pytest.approx(63.595, abs=1e-3)
    with pytest.raises(ValueError, match='shooting_polish'):
        SolverOptions(shooting_polish='on')


def test_only_problems_that_ask_for_it_are_polished():
    problem = make_problem('vanderpol')
    assert problem.shooting_segment is None
    result = solve_bangbang(problem, seed=0)
    assert result.shooting is None
    assert result.t_f == pytest.approx(KNOWN_OPTIMA['vanderpol']['t_f'], abs=1e-4)
    assert surfacing_problem(make_model('paper')).shooting_segment is None
    # a pitch-bounded REMUS plan rides its bound on a hold arc: no unstable equilibrium to polish
    remus = make_model('remus100')
    assert surfacing_problem(remus, max_pitch_deg=30.0).shooting_segment is None
    assert surfacing_problem(remus).shooting_segment == 5.0
    with pytest.raises(ValueError, match='shooting_segment'):
        BangBangProblem(**{**_fields(problem), 'shooting_segment': -1.0})
    with pytest.raises(ValueError, match='segment'):
        refine_multiple_shooting(problem, [1.0], [1.0], segment=0.0)


def _fields(problem):
    return {f.name: getattr(problem, f.name) for f in fields(problem)}
