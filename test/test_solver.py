"""Solver core against the verified optima of NOTES.md, plus its building blocks."""

import math

from auv_bangbang.solver.batch import propagate_batch
from auv_bangbang.solver.benchmarks import KNOWN_OPTIMA, make_problem
from auv_bangbang.solver.problem import BangBangProblem
from auv_bangbang.solver.search import solve_bangbang, SolverOptions
from auv_bangbang.solver.structure import collapse_arcs
from auv_bangbang.solver.trajectory import simulate_arcs
import numpy as np
import pytest


@pytest.mark.parametrize('seed', [0, 1, 2])
@pytest.mark.parametrize('name', ['vanderpol', 'rayleigh', 'f8'])
def test_benchmark_reaches_true_optimum(name, seed):
    known = KNOWN_OPTIMA[name]
    result = solve_bangbang(make_problem(name), seed=seed)
    assert result.success, result.message
    assert abs(result.t_f - known['t_f']) < 1e-4
    assert result.terminal_error <= 1e-8
    assert result.n_switches == len(known['arcs']) - 1
    assert result.first_control == known['first_sign']
    np.testing.assert_allclose(result.arcs, known['arcs'], atol=1e-4)
    np.testing.assert_allclose(result.switch_times, np.cumsum(known['arcs'])[:-1], atol=1e-4)
    # the structure search started at 4 switches and explored both signs
    tried = {(s['n_switches'], s['first_control']) for s in result.structures}
    assert (4, 1) in tried and (4, -1) in tried


def test_screening_stops_on_structures_that_cannot_reach_the_target():
    problem = make_problem('rayleigh')
    full = solve_bangbang(problem, seed=0, screen_stall=0)
    stopped = solve_bangbang(problem, seed=0)  # screen_stall 5
    assert full.success and stopped.success
    assert stopped.t_f == pytest.approx(full.t_f, abs=1e-9)
    assert stopped.t_f == pytest.approx(KNOWN_OPTIMA['rayleigh']['t_f'], abs=1e-4)
    assert stopped.nfev < 0.6 * full.nfev
    with pytest.raises(ValueError, match='screen_stall'):
        SolverOptions(screen_stall=-1)


def test_screening_from_a_schedule_the_cut_excludes_stalls():
    """A screening SLSQP that sits on the incumbent, above its cut, stops as a miss does."""
    from auv_bangbang.solver.screening import screen_arcs
    from auv_bangbang.vehicle.models import make_model
    from auv_bangbang.vehicle.surfacing import surfacing_problem

    problem = surfacing_problem(make_model('paper'))
    controls = problem.controls(1, -1)
    best = solve_bangbang(problem, seed=0, initial_switches=1, max_switches=1, first_signs=(-1,))
    assert best.t_f == pytest.approx(21.8674, abs=1e-4)
    screen = {'max_iterations': 40, 'stall_iterations': 5, 'stall_above': 1e-3}
    [free] = screen_arcs(problem, controls, [best.arcs], problem.swarm_step, **screen)
    assert 'stalled' not in free.message and free.terminal_error < 1e-9  # no cut: on target
    [cut] = screen_arcs(
        problem, controls, [best.arcs], problem.swarm_step, t_max=0.999 * best.t_f, **screen
    )
    assert not cut.success and 'stalled' in cut.message and cut.nit <= 10  # not 40 iterations
    assert cut.terminal_error < 1e-9  # on the target all along: the cut is what it misses


def test_result_trajectory_and_dict():
    result = solve_bangbang(make_problem('vanderpol'), seed=3)
    p = result.problem
    states = result.sample([0.0, result.t_f])
    np.testing.assert_allclose(states[0], p.x0)
    np.testing.assert_allclose(states[1], result.terminal_state, atol=1e-12)
    assert result.control_at([0.0])[0] == result.controls[0]
    assert result.control_at([result.t_f])[0] == result.controls[-1]
    d = result.to_dict()
    for key in (
        't_f',
        'arcs',
        'switch_times',
        'first_control',
        'terminal_error',
        'success',
        'wall_time',
        'structures',
        'nfev',
    ):
        assert key in d
    assert d['structures'] and all('t_f' in s and 'n_switches' in s for s in d['structures'])


def test_penalty_mode_is_biased_and_exact_mode_removes_it():
    problem = make_problem('vanderpol')
    exact = solve_bangbang(problem, seed=0, sqp_mode='exact')
    penalty = solve_bangbang(problem, seed=0, sqp_mode='penalty')
    assert exact.terminal_error <= 1e-8
    assert penalty.terminal_error > 1e-5
    assert penalty.terminal_error > 100 * exact.terminal_error
    # the penalty answer trades terminal accuracy for time: it is shorter than the optimum
    assert penalty.t_f < exact.t_f


def test_zero_length_arcs_are_collapsed():
    arcs, controls = collapse_arcs([1.0, 1e-9, 2.0, 0.5], [1, -1, 1, -1], 1e-6)
    np.testing.assert_allclose(arcs, [3.0, 0.5])
    np.testing.assert_array_equal(controls, [1, -1])
    arcs, controls = collapse_arcs([0.0, 1.0, 2.0], [1, -1, 1], 1e-6)
    np.testing.assert_allclose(arcs, [1.0, 2.0])
    np.testing.assert_array_equal(controls, [-1, 1])
    # Van der Pol from a one-sign search of 4 switches collapses to the 1-switch answer
    result = solve_bangbang(
        make_problem('vanderpol'), seed=0, first_signs=(1,), max_switches=4, initial_switches=4
    )
    assert result.n_switches == 1 and result.first_control == -1


def test_batched_rk4_matches_adaptive_integrator():
    for name, known in KNOWN_OPTIMA.items():
        p = make_problem(name)
        controls = p.controls(len(known['arcs']) - 1, known['first_sign'])
        x_rk4, _, _ = propagate_batch(p, np.array([known['arcs']]), controls, p.accurate_step)
        x_ref = simulate_arcs(p, known['arcs'], controls).final_state
        np.testing.assert_allclose(x_rk4[0], x_ref, atol=1e-9)
        # the known arcs really reach the target (to the 7 printed digits)
        assert p.terminal_error(x_ref) < 1e-5


def test_plain_numpy_dynamics_work_without_compilation():
    def vdp(x, u):
        return np.stack([x[:, 1], -x[:, 0] - (x[:, 0] ** 2 - 1.0) * x[:, 1] + u], axis=1)

    plain = BangBangProblem(
        name='vdp-numpy', dynamics=vdp, x0=(1.0, 1.0), target=(0.0, 0.0), u_max=1.0
    )
    compiled = make_problem('vanderpol')
    arcs = np.array([[0.7, 2.3], [0.5, 1.0]])
    controls = compiled.controls(1, -1)
    a = propagate_batch(plain, arcs, controls, 0.01)
    b = propagate_batch(compiled, arcs, controls, 0.01)
    np.testing.assert_allclose(a[0], b[0], rtol=1e-12, atol=1e-12)
    # lockstep screening needs compiled dynamics: plain ones are screened one start at a time
    from auv_bangbang.solver.screening import screen_arcs

    screens = screen_arcs(plain, controls, arcs[:1], 0.01, max_iterations=30)
    assert screens[0].terminal_error < 1e-6 and screens[0].t_f == pytest.approx(3.0952, abs=2e-3)


def test_path_bounds_are_penalised():
    p = make_problem('vanderpol')
    bounded = BangBangProblem(
        name='vdp-bounded',
        dynamics=p.dynamics,
        x0=p.x0,
        target=p.target,
        u_max=1.0,
        path_lower={1: 0.5},
    )
    _, violation, _ = propagate_batch(
        bounded, np.array([[0.7, 2.3]]), bounded.controls(1, -1), 0.01
    )
    assert violation[0] > 0.0
    _, free, _ = propagate_batch(p, np.array([[0.7, 2.3]]), p.controls(1, -1), 0.01)
    assert free[0] == 0.0


def test_threads_split_the_swarm_and_the_structures_without_changing_a_digit():
    p = make_problem('f8')
    rng = np.random.default_rng(3)
    zeta = rng.uniform(0.0, 2.0, size=(37, 4))
    controls = p.controls(3, 1)
    kwargs = {'shared_steps': False, 'free_last': True, 'penalty': 10.0, 'penalty_form': 'norm'}
    one = propagate_batch(p, zeta, controls, p.swarm_step, **kwargs)
    split = propagate_batch(p, zeta, controls, p.swarm_step, threads=3, **kwargs)
    for a, b in zip(one, split):
        np.testing.assert_array_equal(a, b)
    a = solve_bangbang(p, seed=2)
    b = solve_bangbang(p, seed=2, threads=2)  # each wave's structures on two threads
    np.testing.assert_array_equal(a.arcs, b.arcs)
    assert a.nfev == b.nfev and a.t_f == pytest.approx(KNOWN_OPTIMA['f8']['t_f'], abs=1e-4)
    assert a.structures == b.structures
    # one at a time until one is feasible, then a wave of several under that one's cut
    first = next(i for i, s in enumerate(a.structures) if s['feasible'])
    cuts = [s['t_max'] for s in a.structures]
    assert set(cuts[: first + 1]) == {None}
    assert cuts[first + 1] == cuts[first + 2] == cuts[first + 3] < a.structures[first]['t_f']


def test_parallel_starts_search_both_signs_first_with_the_same_plan_on_any_thread_count():
    from auv_bangbang.guidance.planning import PLANNER_SEARCH
    from auv_bangbang.vehicle.models import make_model
    from auv_bangbang.vehicle.surfacing import surfacing_problem

    p = surfacing_problem(make_model('paper'))
    options = SolverOptions(**PLANNER_SEARCH)  # parallel_starts, as the planner searches
    one = solve_bangbang(p, options=options, seed=4)
    two = solve_bangbang(p, options=options, seed=4, threads=2)
    np.testing.assert_array_equal(one.arcs, two.arcs)
    assert one.structures == two.structures and one.nfev == two.nfev
    assert one.t_f == pytest.approx(21.8674, abs=1e-4) and one.first_control == -1
    keys = [(s['n_switches'], s['first_control'], s['t_max']) for s in one.structures]
    assert keys[:2] == [(1, -1, None), (1, 1, None)]  # both starts, no incumbent yet
    cut = one.structures[0]['t_f'] * (1 - options.cut_fraction)
    assert [k[2] for k in keys[2:]] == pytest.approx([cut] * 4)  # then one wave under its cut


def test_embed_schedule_adds_zero_arcs_where_a_structure_holds_a_schedule():
    from auv_bangbang.solver.structure import embed_schedule

    def embed(into):
        return [z.tolist() for z in embed_schedule([50.0, 4.0], [-1, 1], into, zero=1e-6)]

    assert embed([1, -1, 1]) == [[1e-6, 50.0, 4.0]]  # one switch more: a zero arc first
    assert embed([-1, 1, -1]) == [[50.0, 4.0, 1e-6]]  # or last
    # two more: a zero arc inside an arc, which its two pieces share
    assert embed([-1, 1, -1, 1]) == [[50.0, 2.0, 1e-6, 2.0], [25.0, 1e-6, 25.0, 4.0]]
    assert embed([1, -1, 1, -1]) == [[1e-6, 50.0, 4.0, 1e-6]]
    assert embed([1, -1]) == [] and embed([-1]) == []  # no more arcs: no way to hold it
    assert embed_schedule([1.0, 2.0], [1, -1], [1, -1] * 4, max_zero=2) == []  # 3 zeros needed


def test_screening_the_incumbent_finds_a_narrow_basin_a_short_swarm_misses():
    """From a state along REMUS's unbounded climb, a 0.37 s pulse first saves 1.6 s."""
    from dataclasses import replace

    from auv_bangbang.guidance.planning import PLANNER_SEARCH, solve_surfacing, SurfacingRequest
    from auv_bangbang.vehicle.models import make_model

    model = make_model('remus100')
    request = SurfacingRequest(
        model='remus100',
        constants=(),
        fin_limit=model.fin_limit,
        start=(1.4708, 0.102, 0.0855, 0.7039, 9.0524, 47.5953),
        pitch_deg=10.0,
        options=dict(PLANNER_SEARCH, threads=1),  # 4 stall iterations, the incumbent screened
        max_pitch_deg=None,
    )
    for seed in range(4):
        plan = solve_surfacing(replace(request, seed=seed))
        assert plan['t_f'] == pytest.approx(55.7096, abs=1e-3), seed
        assert plan['arcs'][0] == pytest.approx(0.367, abs=1e-3) and plan['controls'][0] > 0
    alone = replace(request, seed=1, options=dict(request.options, screen_incumbent=False))
    assert solve_surfacing(alone)['t_f'] == pytest.approx(57.314, abs=1e-3)  # the swarm alone


def test_step_counts_put_groups_that_share_steps_in_one_call():
    from auv_bangbang.solver.batch import shared_step_propagator, step_counts

    p = make_problem('f8')
    controls = p.controls(3, 1)
    rng = np.random.default_rng(5)
    groups = [rng.uniform(0.1, 2.0, size=(n, 4)) for n in (1, 5, 3)]
    run = shared_step_propagator(p, controls, p.swarm_step)
    alone = [run(g) for g in groups]  # each group shares its own step counts
    counts = np.concatenate(
        [np.repeat(step_counts(g, p.swarm_step).max(axis=0)[None], len(g), 0) for g in groups]
    )
    together = run(np.concatenate(groups), counts)
    for got, want in zip(together[:2], zip(*alone)):
        np.testing.assert_array_equal(got, np.concatenate(want))
    # all rows sharing one count (the plain call) integrate differently
    assert not np.array_equal(run(np.concatenate(groups))[0], together[0])


def test_direct_slsqp_driver_takes_scipys_iterations(monkeypatch):
    """The lean SLSQP loop gives scipy.optimize.minimize's answers digit for digit."""
    from auv_bangbang.solver import sqp
    from auv_bangbang.vehicle.models import make_model
    from auv_bangbang.vehicle.surfacing import surfacing_problem

    vdp = make_problem('vanderpol')
    remus = surfacing_problem(make_model('remus100'), max_pitch_deg=30.0)  # a path bound
    cases = [
        (vdp, vdp.controls(4, 1), {}),
        (vdp, vdp.controls(4, 1), {'t_max': 3.0, 'stall_iterations': 5, 'stall_above': 1e-5}),
        (remus, remus.controls(1, -1), {'stall_iterations': 5, 'stall_above': 1e-5}),
    ]
    rng = np.random.default_rng(0)
    stalled = 0
    for problem, controls, kwargs in cases:
        lo, hi = problem.arc_bounds
        for _ in range(4):
            start = lo + rng.random(controls.size) * min(hi - lo, 40.0) / controls.size
            kwargs = {'steps': (problem.swarm_step,), 'max_iterations': 40, **kwargs}
            direct = sqp.refine_arcs(problem, controls, start, **kwargs)
            with monkeypatch.context() as patch:
                patch.setattr(sqp, '_slsqp_kernel', None)  # scipy.optimize.minimize
                scipy_run = sqp.refine_arcs(problem, controls, start, **kwargs)
            np.testing.assert_array_equal(direct.x, scipy_run.x)
            assert (direct.nit, direct.nfev, direct.success, direct.message) == (
                scipy_run.nit,
                scipy_run.nfev,
                scipy_run.success,
                scipy_run.message,
            )
            stalled += direct.message.startswith('infeasibility stalled')
    assert stalled >= 1  # the stall stop was exercised on both paths


def test_lockstep_screening_gives_each_start_its_own_answer():
    """screen_arcs batches the integrations of many SLSQP runs; each run's answer is unchanged."""
    from auv_bangbang.solver.screening import screen_arcs
    from auv_bangbang.solver.sqp import refine_arcs
    from auv_bangbang.vehicle.models import make_model
    from auv_bangbang.vehicle.surfacing import surfacing_problem

    vdp = make_problem('vanderpol')
    remus = surfacing_problem(make_model('remus100'), max_pitch_deg=30.0)
    cases = [
        (vdp, vdp.controls(4, 1), None),
        (vdp, vdp.controls(4, 1), 3.09),
        (remus, remus.controls(1, -1), None),
    ]
    rng = np.random.default_rng(1)
    outcomes = []
    for problem, controls, t_max in cases:
        lo, hi = problem.arc_bounds
        starts = lo + rng.random((12, controls.size)) * min(hi - lo, 80.0) / controls.size
        kwargs = {
            'max_iterations': 40,
            't_max': t_max,
            'stall_iterations': 5,
            'stall_above': 1e-5,
            'stall_at_cut': 6,
        }
        together = screen_arcs(problem, controls, starts, problem.swarm_step, **kwargs)
        assert len(together) == len(starts)
        for start, got in zip(starts, together):
            alone = refine_arcs(problem, controls, start, steps=(problem.swarm_step,), **kwargs)
            np.testing.assert_array_equal(got.x, alone.x)
            assert (got.nit, got.nfev, got.message) == (alone.nit, alone.nfev, alone.message)
            assert (got.terminal_error, got.violation) == (alone.terminal_error, alone.violation)
        outcomes.append({r.nit for r in together})
        outcomes.append({r.terminal_error < 1e-6 for r in together})
    # the runs ended at different rounds, and some reached the target while others did not
    assert all(len(nits) > 1 for nits in outcomes[::2])
    assert True in outcomes[1] and outcomes[3] == {False}  # nothing beats 3.0952 s under 3.09


def test_same_seed_same_answer_and_start_override():
    a = solve_bangbang(make_problem('rayleigh'), seed=7)
    b = solve_bangbang(make_problem('rayleigh'), seed=7)
    np.testing.assert_array_equal(a.arcs, b.arcs)
    assert a.nfev == b.nfev
    moved = solve_bangbang(make_problem('vanderpol', x0=[0.5, 0.5]), seed=0)
    assert moved.success and moved.terminal_error <= 1e-8
    assert abs(moved.t_f - 3.0952) > 0.05


@pytest.mark.parametrize(
    'call, words',
    [
        (lambda: make_problem('nosuch'), 'nosuch'),
        (lambda: make_problem('f8', x0=[0.1, 0.2]), 'f8'),
        (lambda: make_problem('vanderpol', x0=[np.nan, 1.0]), 'vanderpol'),
        (
            lambda: BangBangProblem(
                name='bad', dynamics=None, x0=(0, 0), target=(0, 0), u_max=1, arc_bounds=(5.0, 1.0)
            ),
            'bad',
        ),
        (
            lambda: BangBangProblem(
                name='levels', dynamics=None, x0=(0,), target=(0,), u_max=1, u_min=1
            ),
            'levels',
        ),
        (lambda: make_problem('rayleigh').controls(-1, 1), 'rayleigh'),
        (lambda: SolverOptions(sqp_mode='newton'), 'sqp_mode'),
        (lambda: SolverOptions(threads=0), 'threads'),
        (lambda: SolverOptions(initial_switches=9, max_switches=8), 'initial_switches'),
    ],
)
def test_bad_input_raises_value_error_naming_it(call, words):
    with pytest.raises(ValueError, match=words):
        call()


#: The structure search without its later remedies: no screens from a fresh spread where a swarm
#: found no basin, no second search of structures searched under a loose cut.
EARLIER = {'collapse_screens': 0, 'revisit_rounds': 0}


@pytest.mark.parametrize('seed', [3, 4])
def test_f8_from_an_untested_start_reaches_the_global_optimum_past_a_collapse(seed):
    # from 20 deg of angle of attack these seeds ended on a collapsed 2-switch schedule, a local
    # optimum 0.55 % above the 5-switch one (its first arc 2 ms): pulses re-inserted into the
    # collapse find it (bench/bench_reliability.py measures random starts)
    problem = make_problem('f8', x0=[np.deg2rad(20.0), 0.0, 0.0])
    before = solve_bangbang(problem, seed=seed, reinsert_pulses=False, rescreen=0, **EARLIER)
    assert before.success and before.t_f == pytest.approx(3.51878, abs=1e-5)
    assert before.n_switches == 2
    result = solve_bangbang(problem, seed=seed)
    assert result.success and result.t_f == pytest.approx(3.49964, abs=1e-5)
    assert result.n_switches == 5 and result.arcs[0] < 0.01


def test_a_structure_whose_screens_all_stalled_is_screened_on_not_called_infeasible():
    # F8 from 20 deg, seed 3: every screen of the 4-switch structure starting at +1 stopped on
    # the stall cut, which reported it infeasible; run on without the cut, it reaches the target
    problem = make_problem('f8', x0=[np.deg2rad(20.0), 0.0, 0.0])

    def first(result):
        return next(
            s for s in result.structures if (s['n_switches'], s['first_control']) == (4, 1)
        )

    stalled = first(solve_bangbang(problem, seed=3, rescreen=0, reinsert_pulses=False, **EARLIER))
    screened_on = first(solve_bangbang(problem, seed=3, reinsert_pulses=False, **EARLIER))
    assert not stalled['feasible'] and screened_on['feasible']
    with pytest.raises(ValueError, match='rescreen'):
        SolverOptions(rescreen=-1)


def test_pulse_candidates_put_one_pulse_of_the_other_level_into_each_bang_arc():
    from auv_bangbang.solver.reinsert import pulse_candidates

    problem = make_problem('vanderpol')
    arcs, controls = np.array([1.0, 2.0]), np.array([-1.0, 1.0])
    found = pulse_candidates(problem, arcs, controls, pulse=0.1, positions=2, max_arcs=4)
    assert found
    for trial_arcs, trial_controls in found:
        assert trial_arcs.sum() == pytest.approx(3.0)  # the same duration, one pulse more
        assert trial_arcs.size in (3, 4) and np.all(trial_arcs > 0)
        assert np.all(trial_controls[1:] != trial_controls[:-1])  # levels alternate
    # a pulse at an arc's start is a new first arc; at its end it only moves a switch: left out
    assert any(c[0] == 1.0 and a[0] == pytest.approx(0.1) for a, c in found)
    assert all(a.size > 2 for a, _ in found)
    assert not pulse_candidates(problem, arcs, controls, pulse=0.1, positions=2, max_arcs=2)


def test_a_reinserted_pulse_is_kept_only_as_the_verification_confirms_it():
    # F8 from 25.9 deg, seed 0: the search collapsed to 2 switches at 4.32296 s; a re-inserted
    # pulse reaches 3.76794 s, whose schedule the adaptive verification confirms once its last
    # arcs are corrected on it (kept as refined, it missed the target by 6.6e-6)
    problem = make_problem('f8', x0=[0.4518, 0.0, 0.0])
    before = solve_bangbang(problem, seed=0, reinsert_pulses=False, **EARLIER)
    assert before.success and before.t_f == pytest.approx(4.32296, abs=1e-5)
    result = solve_bangbang(problem, seed=0)
    assert result.success and result.terminal_error <= problem.terminal_tolerance
    assert result.t_f == pytest.approx(3.76794, abs=1e-5) and result.n_switches == 3


def test_a_neighbour_structure_with_a_first_pulse_of_12_ms_is_found_behind_an_answer():
    # F8 from 20.8 deg, seed 1 (a start of bench_reliability): the search ends on a 4-switch
    # schedule at 3.706549 s that did not collapse; the optimum is the same schedule after a
    # first arc of 12 ms at the other level (5 switches, 3.703811 s)
    problem = make_problem('f8', x0=[0.3633171048852958, 0.0, 0.0])
    before = solve_bangbang(problem, seed=1, reinsert_pulses='collapsed')
    assert before.success and before.t_f == pytest.approx(3.706549, abs=1e-6)
    assert before.n_switches == 4
    result = solve_bangbang(problem, seed=1)
    assert result.success and result.t_f == pytest.approx(3.703811, abs=1e-6)
    assert result.n_switches == 5 and result.first_control == 1
    assert result.arcs[0] == pytest.approx(0.0124, abs=1e-3)
    assert np.allclose(result.arcs[1:], before.arcs, atol=0.06)


def test_a_swarm_that_found_no_basin_gets_screens_from_a_fresh_spread():
    # F8 from 22.9 deg, seed 0: every structure's swarm ends on the start flown at one level
    # to its closest point, no screen reaches the target, and the search reports none; the
    # screens from a fresh spread find the 3-switch optimum
    problem = make_problem('f8', x0=[0.40034959484612476, 0.0, 0.0])
    before = solve_bangbang(problem, seed=0, collapse_screens=0)
    assert not before.success and 'no switch structure' in before.message
    result = solve_bangbang(problem, seed=0)
    assert result.success and result.t_f == pytest.approx(3.804176, abs=1e-6)
    assert result.n_switches == 3 and result.first_control == 1
    with pytest.raises(ValueError, match='collapse_screens'):
        SolverOptions(collapse_screens=-1)


def test_structures_searched_under_a_loose_cut_are_searched_again_under_the_best():
    # F8 from 29.1 deg, seed 0: the first feasible answer (10.57 s) cut every later structure
    # loosely, and the search ended at 6.546467 s; searched again under that answer's cut, the
    # 5-switch structure starting at +1 finds the optimum at 3.907592 s (3 switches once its
    # zero arcs are dropped)
    problem = make_problem('f8', x0=[0.5075640417905154, 0.0, 0.0])
    before = solve_bangbang(problem, seed=0, revisit_rounds=0)
    assert before.success and before.t_f == pytest.approx(6.546467, abs=1e-6)
    result = solve_bangbang(problem, seed=0)
    assert result.success and result.t_f == pytest.approx(3.907592, abs=1e-6)
    assert result.n_switches == 3
    # the optimum's entry is a second search's, under a cut well below the first loose one
    cuts = [s['t_max'] for s in result.structures if s['t_max'] is not None]
    best = min(result.structures, key=lambda s: s['t_f'])
    assert best['t_f'] < 3.9076 and best['t_max'] < 0.9 * max(cuts)
    with pytest.raises(ValueError, match='revisit_gap'):
        SolverOptions(revisit_gap=0.0)


def test_a_cut_a_few_percent_above_the_best_is_searched_again():
    # F8 from 27.7 deg, seed 1: the 5-switch structure starting at +1 ends at 6.232972 s, and
    # the others were searched under the first answer's cut, 6.4328 s, 3.2 % above it: within a
    # 5 % gap nothing is searched again; within the default 1 % the 5-switch structure starting
    # at -1 finds the optimum at 3.813211 s (3 switches once its zero arcs are dropped)
    problem = make_problem('f8', x0=[0.48302591584788707, 0.0, 0.0])
    before = solve_bangbang(problem, seed=1, revisit_gap=0.05)
    assert before.success and before.t_f == pytest.approx(6.232972, abs=1e-6)
    result = solve_bangbang(problem, seed=1)
    assert SolverOptions().revisit_gap == 0.01
    assert result.success and result.t_f == pytest.approx(3.813211, abs=1e-6)
    assert result.t_f < before.t_f - 2.0
    with pytest.raises(ValueError, match='runner_up_gap'):
        SolverOptions(runner_up_gap=-0.1)


def test_a_structure_that_found_nothing_without_a_cut_is_searched_again():
    # F8 from 29.8 deg, seed 1: the first two structures, searched before any answer (no cut),
    # found none; the 5-switch one found 7.634450 s and cut the rest, none better.  A search
    # without a cut spreads over the whole arc box, the loosest cut of all: searched again
    # under 7.6268 s, the 4-switch structure starting at +1 finds the optimum at 4.013650 s
    problem = make_problem('f8', x0=[0.5206392207947206, 0.0, 0.0])
    before = solve_bangbang(problem, seed=1, revisit_rounds=0)
    assert before.success and before.t_f == pytest.approx(7.634450, abs=1e-6)
    first = before.structures[0]
    assert (first['n_switches'], first['first_control']) == (4, 1)
    assert first['t_max'] is None and not first['feasible']
    result = solve_bangbang(problem, seed=1)
    assert result.success and result.t_f == pytest.approx(4.013650, abs=1e-6)
    again = result.structures[0]
    assert again['feasible'] and again['t_max'] == pytest.approx(7.6268, abs=1e-4)


def test_small_sums_are_numpys_to_the_last_bit():
    from auv_bangbang.solver.slsqp import _total

    rng = np.random.default_rng(3)
    for n in range(21):
        for _ in range(200):
            x = rng.uniform(0.0, 3.0, n) * 10.0 ** rng.integers(-7, 1, n)
            assert _total(x) == float(x.sum())
    for n in (1, 7, 8, 9, 16):
        zeros = np.full(n, -0.0)
        assert math.copysign(1.0, _total(zeros)) == math.copysign(1.0, float(zeros.sum()))


def test_a_pulse_screen_that_sits_on_the_cut_stops_there():
    # Van der Pol's optimum with a pulse of 31 ms put into one of its arcs: SLSQP closes the
    # pulse and circles the optimum, its final time on the cut (the optimum's own), up to its
    # iteration limit; with stall_at_cut it stops after that many iterations at or above the
    # cut, and no screen that ended faster than the optimum is lost (there is none)
    from auv_bangbang.solver.reinsert import pulse_candidates
    from auv_bangbang.solver.screening import screen_arcs
    from auv_bangbang.solver.slsqp import _StallWatch

    problem = make_problem('vanderpol')
    arcs = np.array(KNOWN_OPTIMA['vanderpol']['arcs'])
    t_best = float(np.sum(arcs))
    controls = np.array([-1.0, 1.0, -1.0, 1.0])
    starts = [
        a
        for a, c in pulse_candidates(problem, arcs, controls[:2], 0.01 * t_best, 9, 4)
        if np.array_equal(c, controls)
    ]
    tol = 1e3 * problem.terminal_tolerance
    kwargs = {'max_iterations': 40, 't_max': t_best, 'stall_iterations': 5, 'stall_above': tol}
    before = screen_arcs(problem, controls, starts, problem.swarm_step, **kwargs)
    after = screen_arcs(problem, controls, starts, problem.swarm_step, stall_at_cut=10, **kwargs)
    assert len(starts) >= 15 and sum(r.nit == 40 for r in before) >= 3
    assert max(r.nit for r in after) < 20
    on_cut = [r for r in after if r.message == _StallWatch.AT_CUT_MESSAGE]
    assert len(on_cut) >= 5 and all(r.t_f >= t_best - 1e-9 for r in on_cut)

    def faster(results):
        return [r.t_f for r in results if r.terminal_error <= tol and r.t_f < t_best - 1e-6]

    assert faster(before) == faster(after) == []


def test_pulse_screens_that_leave_the_cut_after_a_few_iterations_are_not_stopped():
    # F8 from 19.3 deg, seed 2: screens of the pulse search sit on the answer's final time for
    # up to 5 iterations, then grow their pulse and end microseconds below it; refined, one of
    # them gives the reference's 4-switch optimum, 6.5 ms faster than the 2-switch answer.
    # Stopped after 2 iterations on the cut, they lose it; the default waits 12
    problem = make_problem('f8', x0=[0.3370969763755448, 0.0, 0.0])
    hasty = solve_bangbang(problem, seed=2, pulse_cut_stall=2)
    assert hasty.success and hasty.t_f == pytest.approx(3.345109, abs=1e-6)
    assert hasty.n_switches == 2
    result = solve_bangbang(problem, seed=2)
    assert SolverOptions().pulse_cut_stall == 12
    assert result.success and result.t_f == pytest.approx(3.338581, abs=1e-6)
    assert result.n_switches == 4
    patient = solve_bangbang(problem, seed=2, pulse_cut_stall=0)
    assert patient.t_f == pytest.approx(result.t_f, abs=1e-9)
    assert result.nfev < 0.9 * patient.nfev
    with pytest.raises(ValueError, match='pulse_cut_stall'):
        SolverOptions(pulse_cut_stall=-1)


def test_reinsert_pulses_takes_its_three_modes_and_the_booleans_of_before():
    assert SolverOptions().reinsert_pulses == 'always'
    assert SolverOptions(reinsert_pulses=True).reinsert_pulses == 'always'
    assert SolverOptions(reinsert_pulses=False).reinsert_pulses == 'off'
    with pytest.raises(ValueError, match='reinsert_pulses'):
        SolverOptions(reinsert_pulses='sometimes')


def test_the_pulses_go_behind_a_runner_up_too():
    # F8 from 22.1 deg, seed 0: the fastest answer (5 switches, 4.049825 s) has no pulse that
    # improves it; behind the runner-up (4 switches, 4.065830 s) a pulse reaches the optimum,
    # 3.997761 s, 5 switches with a first arc of 2.03 s
    problem = make_problem('f8', x0=[0.38544732681763455, 0.0, 0.0])
    before = solve_bangbang(problem, seed=0, reinsert_runners_up=0)
    assert before.success and before.t_f == pytest.approx(4.049825, abs=1e-6)
    result = solve_bangbang(problem, seed=0)
    assert result.success and result.t_f == pytest.approx(3.997761, abs=1e-6)
    assert result.n_switches == 5 and result.arcs[0] == pytest.approx(2.0348, abs=1e-3)
