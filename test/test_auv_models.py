"""AUV depth-plane models: the documented behaviour of NOTES.md."""

from auv_bangbang.auv_models import make_model, simulate_schedule, surfacing_problem
from auv_bangbang.integrate import DivergenceError
from auv_bangbang.solver import solve_bangbang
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


@pytest.mark.parametrize(
    'call, words',
    [
        (lambda: make_model('submarine'), 'submarine'),
        (lambda: make_model('paper', fin_limit=-1.0), 'fin_limit'),
        (lambda: make_model('paper').with_params(mass=3.0), 'unknown parameter'),
        (lambda: surfacing_problem(make_model('paper'), depth=-5.0), 'below the surface'),
        (lambda: surfacing_problem(make_model('paper'), pitch_deg=float('nan')), 'pitch'),
    ],
)
def test_bad_model_input_raises(call, words):
    with pytest.raises(ValueError, match=words):
        call()
