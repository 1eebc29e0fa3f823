"""Fossen's REMUS 100 (``fossen_remus100``): the model family against its published figures."""

import math

from auv_bangbang.guidance.offline import MissionSetup, planner_request, truth_model
from auv_bangbang.guidance.planning import solve_surfacing
from auv_bangbang.solver.integrate import rk4_steps
from auv_bangbang.vehicle.actuator import fin_actuator
from auv_bangbang.vehicle.fossen import FOSSEN_REMUS100, lamb_k_factors
from auv_bangbang.vehicle.models import make_model
from auv_bangbang.vehicle.truth import TruthSimulator
import numpy as np
import pytest


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _coriolis(mass, nu):
    """C(nu) of a 6x6 mass matrix (Fossen 2021, Ch. 3), every term."""
    mass = 0.5 * (mass + mass.T)
    a = mass[:3, :3] @ nu[:3] + mass[:3, 3:] @ nu[3:]
    b = mass[3:, :3] @ nu[:3] + mass[3:, 3:] @ nu[3:]
    c = np.zeros((6, 6))
    c[:3, 3:] = -_skew(a)
    c[3:, :3] = -_skew(a)
    c[3:, 3:] = -_skew(b)
    return c


def _six_dof(state, fin, rpm=923.0):
    """
    Fossen's 6-DOF REMUS 100 written out with its matrices, sway, roll and yaw at zero.

    An independent check of the compiled vertical-plane reduction: the rigid-body mass moved to
    the centre of origin by H(r_bg), the added mass of Lamb's k-factors, both Coriolis matrices
    in full (the added-mass pitch and yaw terms then zeroed, as the model does), the linear
    damping, the hull's lift and drag, the restoring moment, the stern planes and the propeller.
    """
    u, w, q, theta = state[:4]
    rho, length, diam = 1026.0, 1.6, 0.19
    a, b = length / 2, diam / 2
    m = 4 / 3 * math.pi * rho * a * b * b
    ix, iy = 0.4 * m * b * b, 0.2 * m * (a * a + b * b)
    r_bg = np.array([0.0, 0.0, 0.02])
    h = np.eye(6)
    h[:3, 3:] = _skew(r_bg).T
    mrb = h.T @ np.diag([m, m, m, ix, iy, iy]) @ h
    k1, k2, kp = lamb_k_factors(length, diam)
    ma = np.diag([m * k1, m * k2, m * k2, 0.3 * ix, kp * iy, kp * iy])
    mass = mrb + ma
    nu = np.array([u, 0.0, w, 0.0, q, 0.0])
    ca = _coriolis(ma, nu)
    for i, j in ((4, 0), (0, 4), (4, 2), (2, 4), (5, 0), (0, 5), (5, 1), (1, 5)):
        ca[i, j] = 0.0
    speed = math.hypot(u, w)
    weight = m * 9.81
    w_pitch = math.sqrt(weight * 0.02 / mass[4, 4])
    damping = np.diag(
        [
            mass[0, 0] / 20 * math.exp(-3 * speed),
            mass[1, 1] / 20 * math.exp(-3 * speed),
            mass[2, 2] / 20,
            mass[3, 3] * 2 * 0.3 * math.sqrt(weight * 0.02 / mass[3, 3]),
            mass[4, 4] * 2 * 0.8 * w_pitch,
            mass[5, 5] / 1.0,
        ]
    )
    area = 0.7 * length * diam
    alpha = math.atan2(w, u)
    aspect = diam**2 / area
    cl = math.pi * aspect / (1 + math.sqrt(1 + (aspect / 2) ** 2)) * alpha
    cd = 0.42 * math.pi * b * b / area + cl * cl / (math.pi * 0.7 * aspect)
    drag, lift = 0.5 * rho * speed**2 * area * cd, 0.5 * rho * speed**2 * area * cl
    hull = np.array(
        [
            -math.cos(alpha) * drag + math.sin(alpha) * lift,
            0.0,
            -math.sin(alpha) * drag - math.cos(alpha) * lift,
            0.0,
            0.0,
            0.0,
        ]
    )
    restoring = np.array([0.0, 0.0, 0.0, 0.0, 0.02 * weight * math.sin(theta), 0.0])
    n = rpm / 60
    slope = (0.1798 - 0.4566) / 0.6632
    thrust = rho * 0.14**4 * (0.4566 * n * n + slope * 0.944 * speed / 0.14 * n)
    z_s = -0.5 * rho * speed**2 * 2 * 0.00665 * 0.7 * fin
    x_s = -0.5 * rho * speed**2 * 2 * 0.00665 * 0.7 * fin * fin
    tau = np.array([0.9 * thrust + x_s, 0.0, z_s, 0.0, a * z_s, 0.0])
    total = tau + hull - (_coriolis(mrb, nu) + ca + damping) @ nu - restoring
    return np.linalg.solve(mass, total)[[0, 2, 4]]


def test_the_compiled_model_is_the_six_dof_model_in_the_vertical_plane():
    model = make_model('fossen_remus100')
    rng = np.random.default_rng(0)
    for _ in range(20):
        state = np.array(
            [
                rng.uniform(0.8, 2.5),
                rng.normal(0, 0.1),
                rng.normal(0, 0.1),
                rng.normal(0, 0.3),
                0.0,
                20.0,
            ]
        )
        fin = rng.uniform(-model.fin_limit, model.fin_limit)
        out = model.dynamics(state[None], fin)[0]
        np.testing.assert_allclose(out[:3], _six_dof(state, fin), rtol=1e-10, atol=1e-12)
        assert out[3] == state[2]


def test_the_cruise_and_the_steady_pitch_are_the_published_figures():
    model = make_model('fossen_remus100')
    assert model.cruise_speed() == pytest.approx(1.5449, abs=1e-4)  # at 923 rpm
    assert model.start[0] == pytest.approx(model.cruise_speed(), abs=1e-8)
    assert make_model('fossen_remus100', rpm=1200.0).cruise_speed() > 1.9
    # pitch-stable: the nose-up fin limit holds it at +10.5 deg, where Prestero's REMUS goes
    # on to 51 deg
    start = np.array([model.start[0], 0, 0, 0, 0, 1e6])
    held = rk4_steps(model.dynamics, start, -model.fin_limit, 0.01, 30000)[-1]
    assert math.degrees(held[3]) == pytest.approx(10.48, abs=0.01)
    assert abs(held[2]) < 1e-6
    prestero = make_model('remus100')
    start[0] = prestero.start[0]
    steep = rk4_steps(prestero.dynamics, start, -prestero.fin_limit, 0.01, 30000)[-1]
    assert math.degrees(steep[3]) > 45.0
    # its constants: the hydrodynamic ones are what a drawn vehicle may differ in
    constants = model.uncertain_constants()
    assert {'Cd', 'CL_delta_s', 'zeta_pitch', 'k2', 'KT_0'} <= set(constants)
    assert not {'L', 'diam', 'zg', 'rpm'} & set(constants)
    assert set(model.constants()) == set(FOSSEN_REMUS100)


def test_the_fin_held_nose_up_surfaces_in_the_published_time():
    # the fin at -7 deg from 50 m through the 0.1 s servo: 197.65 s, arriving at 10.48 deg
    model = make_model('fossen_remus100')
    assert fin_actuator('fossen_remus100').time_constant == pytest.approx(0.1)
    sim = TruthSimulator(model, 0.01)
    sim.set_fin(-model.fin_limit)
    t = 0.0
    while sim.status == 'running' and t < 400:
        t += 1.0
        sim.advance(t)
    assert sim.status == 'surfaced'
    assert sim.event_time == pytest.approx(197.65, abs=0.01)
    assert math.degrees(sim.state[3]) == pytest.approx(10.48, abs=0.01)


def test_the_planner_finds_its_own_optimum():
    # as a planning model: its t* from 50 m at 10 deg is the fin held nose up and a short
    # nose-down arc to arrive at 10 deg instead of 10.5
    setup = MissionSetup.preset('closed_loop', model='fossen_remus100')
    plan = solve_surfacing(planner_request(setup, truth_model(setup).start))
    assert plan['success']
    assert plan['t_f'] == pytest.approx(197.546, abs=2e-3)
    assert plan['t_f'] < 197.65
    np.testing.assert_allclose(np.degrees(plan['fins']), [-7.0, 7.0])
    assert plan['t_f'] - plan['fin_times'][-1] < 0.5


def test_a_vehicle_of_another_family_flies_under_the_planners_model():
    setup = MissionSetup.preset(
        'closed_loop',
        model='remus100',
        truth_model='fossen_remus100',
        truth_constants=('Cd*1.1',),
        model_constants=('M_uud*0.9',),
    )
    vehicle = truth_model(setup)
    assert vehicle.name == 'fossen_remus100'
    assert vehicle.constants()['Cd'] == pytest.approx(0.462)
    assert vehicle.start[0] == pytest.approx(1.5449, abs=1e-4) and vehicle.start[5] == 50.0
    from auv_bangbang.guidance.offline import truth_actuator

    assert truth_actuator(setup).time_constant == pytest.approx(0.1)
    planner = planner_request(setup, vehicle.start)  # the planner's model and constants
    assert planner.model == 'remus100' and planner.constants == ('M_uud*0.9',)
    own = planner_request(setup, vehicle.start, truth=True)  # the vehicle's own optimum
    assert own.model == 'fossen_remus100' and own.constants == ('Cd*1.1',)
    assert own.max_pitch_deg is None and planner.max_pitch_deg == 30.0
    with pytest.raises(ValueError, match='truth_model'):
        MissionSetup(model='remus100', truth_model='paper_literal')
    with pytest.raises(ValueError, match='unknown constant'):
        truth_model(
            MissionSetup(
                model='remus100', truth_model='fossen_remus100', truth_constants=('M_uud*0.9',)
            )
        )
