"""The disturbance observer, the constants estimator, the state filter: what the model misses."""

from dataclasses import replace
import math

from auv_bangbang.guidance.kalman import StateFilter
from auv_bangbang.guidance.observers import ConstantsEstimator, DisturbanceEstimator
from auv_bangbang.guidance.planning import (
    attribute_disturbance,
    request_model,
    SurfacingRequest,
    with_filter_estimate,
)
from auv_bangbang.guidance.presets import estimates_constants, GuidanceSettings
from auv_bangbang.vehicle.actuator import FinActuator
from auv_bangbang.vehicle.models import make_model
from auv_bangbang.vehicle.truth import DEFAULT_NOISE, SensorModel, TruthSimulator
import numpy as np
import pytest


#: the estimators are tested against a known model error: the fin is its command here
IDEAL_FIN = FinActuator()


def fly(truth, model, seconds=4.0, sensor=None, window=3.0, observer=None):
    """Fly ``truth`` with a varying fin, feeding an observer of ``model`` at 20 Hz."""
    sim = TruthSimulator(truth, 0.005, sensor or SensorModel(), actuator=IDEAL_FIN)
    observer = observer or DisturbanceEstimator(model, window=window)
    estimates = []
    for k in range(int(seconds * 20) + 1):
        y = sim.measure()
        observer.add(y.stamp, y.state, sim.fin)  # the fin held up to now
        estimates.append(observer.estimate())
        sim.set_fin(math.radians(-5.0 + 4.0 * math.sin(0.8 * y.stamp)))
        sim.advance((k + 1) / 20.0)
    return estimates


@pytest.mark.parametrize('name', ['paper', 'remus100'])
def test_a_known_disturbance_is_recovered(name):
    model = make_model(name)
    disturbance = np.array([0.01, -0.02, 0.004])  # m/s^2, m/s^2, rad/s^2
    estimates = fly(model.with_disturbance(*disturbance), model)
    assert estimates[0] is None and estimates[40] is None  # the window is not filled yet
    np.testing.assert_allclose(estimates[-1], disturbance, rtol=0.02, atol=2e-4)
    # the model itself shows none
    np.testing.assert_allclose(fly(model, model)[-1], 0.0, atol=2e-4)


def test_a_weaker_thruster_shows_as_a_surge_deceleration_through_the_noise():
    model = make_model('paper')
    truth = model.with_constants(['thrust*0.95'])
    sensor = SensorModel(noise=DEFAULT_NOISE, seed=3)
    estimate = fly(truth, model, seconds=5.0, sensor=sensor)[-1]
    # the surge equation's thrust term, 5 % of it, at the start speed
    expected = -0.05 * model.params['thrust'] * model.params['table'][0][10]
    assert estimate[0] == pytest.approx(expected, rel=0.2)


def fly_over_a_transport(truth, model, sensor, shuffle_seed, seconds=4.0):
    """
    As :func:`fly`, the observer fed as a node is: stamped fin feedback and odometry.

    Each topic is delivered in order, each message 0-3 odometry periods late at random, so
    the two topics interleave arbitrarily.
    """
    sim = TruthSimulator(truth, 0.005, sensor, actuator=IDEAL_FIN)
    messages = []  # (arrival, kind, stamp, payload)
    delays = np.random.default_rng(shuffle_seed)
    last = {'odom': 0.0, 'fin': 0.0}

    def send(kind, stamp, payload):
        last[kind] = max(last[kind], stamp + delays.uniform(0, 0.15))
        messages.append((last[kind], kind, stamp, payload))

    for k in range(int(seconds * 20) + 1):
        y = sim.measure()
        send('odom', y.stamp, y.state)
        sim.set_fin(math.radians(-5.0 + 4.0 * math.sin(0.8 * sim.t)))
        sim.advance((k + 1) / 20.0)
        send('fin', sim.t, sim.fin)
    observer = DisturbanceEstimator(model)
    for _, kind, stamp, payload in sorted(messages, key=lambda m: m[0]):
        if kind == 'odom':
            observer.measured(stamp, payload)
        else:
            observer.fin_applied(stamp, payload)
    return observer


@pytest.mark.parametrize('latency', [0.0, 0.12])
def test_fin_feedback_pairs_by_stamp_whatever_the_arrival_order(latency):
    model = make_model('paper')
    disturbance = np.array([0.01, -0.02, 0.004])
    truth = model.with_disturbance(*disturbance)
    sensor = SensorModel(latency=latency)
    observer = fly_over_a_transport(truth, model, sensor, shuffle_seed=1)
    # every odometry whose fin was reported is in, and the fins no later one needs are gone
    assert observer.samples[-1][0] == pytest.approx(4.0 - latency, abs=1e-9)
    assert len(observer._fins) <= 5
    np.testing.assert_allclose(observer.estimate(), disturbance, rtol=0.02, atol=2e-4)
    # each odometry paired with the fin last commanded when it is measured (exact without
    # latency): with latency the odometry's interval had an earlier fin, and the varying fin
    # makes a disturbance of its own
    sim = TruthSimulator(truth, 0.005, sensor, actuator=IDEAL_FIN)
    naive, fin = DisturbanceEstimator(model), 0.0
    for k in range(81):
        y = sim.measure()
        naive.add(y.stamp, y.state, fin)
        fin = sim.set_fin(math.radians(-5.0 + 4.0 * math.sin(0.8 * sim.t)))
        sim.advance((k + 1) / 20.0)
    if latency:
        assert abs(naive.estimate()[2] - disturbance[2]) > 5 * abs(
            observer.estimate()[2] - disturbance[2]
        )


def test_the_observer_starts_again_when_time_goes_back_and_refuses_bad_samples():
    model = make_model('paper')
    observer = DisturbanceEstimator(model, window=1.0)
    for k in range(30):
        observer.add(k * 0.05, model.start, 0.0)
    assert observer.estimate() is not None
    observer.add(0.0, model.start, 0.0)  # a reset simulator
    assert len(observer.samples) == 1 and observer.estimate() is None
    observer.add(0.05, [math.nan] * 6, 0.0)
    observer.add(0.05, model.start, math.inf)
    assert len(observer.samples) == 1
    with pytest.raises(ValueError, match='window'):
        DisturbanceEstimator(model, window=0.0)
    with pytest.raises(ValueError, match='disturbance'):
        model.with_disturbance(math.nan)


@pytest.mark.parametrize(
    'name, changes',
    [
        ('paper', {'c3': 1.06, 'c7': 0.93, 'thrust': 0.96}),
        ('remus100', {'M_uud': 0.92, 'M_uw': 1.07, 'X_prop': 1.05}),
    ],
)
def test_the_constants_estimator_recovers_changed_constants(name, changes):
    model = make_model(name)
    truth = model.with_constants([f'{n}*{f}' for n, f in changes.items()])
    names = tuple(changes) + (('a3', 'b7') if name == 'paper' else ('Z_uud', 'Z_ww'))
    estimator = ConstantsEstimator(model, window=8.0, names=names)
    estimates = fly(truth, model, seconds=8.0, observer=estimator)
    assert estimates[10] is None  # less than 3/4 of 3 s of data
    found = estimates[-1]
    for n in names:  # the changed ones, and unchanged ones beside them
        assert found[n] == pytest.approx(changes.get(n, 1.0), abs=0.01), n
    # the model itself shows no change
    same = fly(model, model, seconds=8.0, observer=ConstantsEstimator(model, 8.0, names))[-1]
    assert all(abs(f - 1.0) < 3e-3 for f in same.values())  # (the trapezoid of 0.05 s)


def test_with_the_fin_held_the_estimator_shares_what_it_cannot_tell_apart():
    # a stronger fin and a weaker drag moment look alike while the fin is held: the prior
    # splits the pitch acceleration the model misses between them
    model = make_model('paper')
    truth = model.with_constants(['c7*1.08'])
    sim = TruthSimulator(truth, 0.005, SensorModel(), actuator=IDEAL_FIN)
    estimator = ConstantsEstimator(model, window=3.0, names=('c3', 'c7'))
    sim.set_fin(math.radians(-7.0))
    for k in range(81):
        y = sim.measure()
        estimator.add(y.stamp, y.state, sim.fin)
        sim.advance((k + 1) / 20.0)
    found = estimator.estimate()
    assert 1.0 < found['c7'] < 1.08 and found['c3'] != pytest.approx(1.0, abs=1e-3)
    with pytest.raises(ValueError, match='spread'):
        ConstantsEstimator(model, spread=1.5)
    with pytest.raises(ValueError, match='unknown constant'):
        ConstantsEstimator(model, names=('nope',))


def filter_flight(truth, model, sensor, seconds, **settings):
    """Fly ``truth`` with a varying fin; return (true states, measured, filtered) at 20 Hz."""
    sim = TruthSimulator(truth, 0.005, sensor, actuator=IDEAL_FIN)
    state_filter = StateFilter(model, noise=sensor.state_noise(), **settings)
    true, measured, filtered = [], [], []
    for k in range(int(seconds * 20) + 1):
        y = sim.measure()
        state_filter.add(y.stamp, y.state, sim.fin)  # the fin held up to now
        true.append(sim.state.copy())
        measured.append(y.state)
        filtered.append(state_filter.state_at(y.stamp))
        sim.set_fin(math.radians(-5.0 + 4.0 * math.sin(0.8 * y.stamp)))
        sim.advance((k + 1) / 20.0)
    return np.array(true), np.array(measured), np.array(filtered), state_filter


@pytest.mark.parametrize('name', ['paper', 'remus100'])
def test_the_state_filter_takes_most_of_the_noise_out_of_the_odometry(name):
    model = make_model(name)
    sensor = SensorModel(noise=DEFAULT_NOISE, seed=5)
    true, measured, filtered, _ = filter_flight(model, model, sensor, seconds=10.0)
    settled = slice(40, None)  # after 2 s
    raw = np.std(measured[settled] - true[settled], axis=0)
    left = np.std(filtered[settled] - true[settled], axis=0)
    # w, pitch and depth, the channels a replan's arrival pitch depends on most
    for index in (1, 3, 5):
        assert left[index] < 0.5 * raw[index]
    assert filtered[0] == pytest.approx(measured[0])  # it starts from the first measurement


def test_the_state_filter_estimates_a_disturbance_and_its_state_stays_unbiased():
    model = make_model('remus100')
    disturbance = np.array([0.0, -0.02, 0.01])  # m/s^2, m/s^2, rad/s^2
    sensor = SensorModel(noise=DEFAULT_NOISE, seed=2)
    true, _, filtered, state_filter = filter_flight(
        model.with_disturbance(*disturbance),
        model,
        sensor,
        seconds=30.0,
        disturbance_noise=(0.01,) * 3,
    )
    found = state_filter.disturbance
    np.testing.assert_allclose(found[:2], disturbance[:2], atol=0.004)
    # q' shows through q and the pitch alone (the depth is left loose for an unknown current):
    # slower, a third of it after 30 s
    assert 0.2 * disturbance[2] < found[2] < 1.5 * disturbance[2]
    # without it, the same filter trusts its model and lags: its w error carries a bias
    biased = filter_flight(model.with_disturbance(*disturbance), model, sensor, seconds=30.0)
    last = slice(-200, None)
    assert abs(np.mean(filtered[last, 1] - true[last, 1])) < 0.5 * abs(
        np.mean(biased[2][last, 1] - biased[0][last, 1])
    )


def test_the_state_filter_estimates_the_water_current_alongside_the_disturbance():
    # a vertical current of 4 cm/s carries the vehicle; the kinematics are exact, so the depth
    # running ahead of u, w and the pitch is the current, and the filter finds it through the
    # default noise (5 cm of depth) while the disturbance estimate stays near zero
    model = make_model('remus100')
    sensor = SensorModel(noise=DEFAULT_NOISE, seed=3)
    true, _, filtered, state_filter = filter_flight(
        model.with_current(0.0, 0.04),
        model,
        sensor,
        seconds=30.0,
        disturbance_noise=(0.01,) * 3,
        current_noise=1e-3,
    )
    north, down = state_filter.current
    assert down == pytest.approx(0.04, abs=0.01) and abs(north) < 0.1
    assert np.all(np.abs(state_filter.disturbance[:2]) < 0.005)
    last = slice(-200, None)
    assert abs(np.mean(filtered[last, 5] - true[last, 5])) < 0.02  # m of depth, unbiased
    # without a current estimate nothing is reported, and bad settings are refused
    assert StateFilter(model).current is None
    with pytest.raises(ValueError, match='current_noise'):
        StateFilter(model, current_noise=0.0)


def test_the_state_filter_restarts_after_a_gap_and_refuses_bad_settings():
    model = make_model('paper')
    state_filter = StateFilter(model, window=1.0)
    assert state_filter.state_at(0.0) is None and state_filter.disturbance is None
    start = model.start.copy()
    state_filter.add(0.0, start, 0.0)
    state_filter.add(0.05, start + [0.01, 0, 0, 0, 0, 0], 0.0)
    state_filter.add(0.05, start, 0.0)  # a repeated stamp is ignored
    state_filter.add(0.1, [math.nan] * 6, 0.0)  # a bad measurement is not evidence
    moved = start + [0, 0, 0, 0, 30.0, -1.0]
    state_filter.add(3.0, moved, 0.0)  # 2.95 s without odometry: start again from it
    assert state_filter.state_at(3.0) == pytest.approx(moved)
    ahead = state_filter.state_at(3.5)  # predicted on with the last fin
    assert ahead[4] > moved[4] + 0.4 * 0.5 * model.start[0]
    with pytest.raises(ValueError, match='six standard deviations'):
        StateFilter(model, noise=(0.1,) * 5)
    with pytest.raises(ValueError, match='process_noise'):
        StateFilter(model, process_noise=(0.0, 0.1, 0.1))
    with pytest.raises(ValueError, match='kinematic_noise'):
        StateFilter(model, kinematic_noise=(0.1, 0.1))
    with pytest.raises(ValueError, match='disturbance_noise'):
        StateFilter(model, disturbance_noise=(math.inf, 0.1, 0.1))


def remus_request(x, **fields):
    """Return a REMUS surfacing request from the state ``x`` (fin limit 7 deg, target 10 deg)."""
    return SurfacingRequest(
        model='remus100',
        constants=(),
        fin_limit=math.radians(7.0),
        start=tuple(x),
        pitch_deg=10.0,
        **fields,
    )


def test_a_disturbance_attributed_to_the_constants_turns_with_the_fin():
    # REMUS with 10 % less fin moment, climbing at 40 deg with the fin at -7 deg: the filter sees
    # a pitch deceleration.  Planned as a constant acceleration it keeps its sign when the fin
    # goes to +7 deg, where the truth's error turns; explained by the uncertain constants it
    # turns with the fin, and the prediction there is twice as good
    nominal = make_model('remus100')
    truth = nominal.with_constants(['M_uud*0.9'])
    x = np.array([1.5117, -0.0018, -0.0967, 0.6948, 36.36, 26.54])  # the nominal plan at 30 s

    def accelerations(model, fin):
        return model.dynamics(x[None, :], math.radians(fin))[0][:3]

    d = accelerations(truth, -7.0) - accelerations(nominal, -7.0)
    request = remus_request(x, disturbance=tuple(d))
    attributed = attribute_disturbance(request, x, math.radians(-7.0))
    model = request_model(replace(attributed, disturbance=(0.0, 0.0, 0.0)))
    explained = accelerations(model, -7.0) + attributed.disturbance
    np.testing.assert_allclose(explained, accelerations(truth, -7.0), atol=1e-3 * abs(d[2]))
    factors = dict(entry.split('*') for entry in attributed.constants)
    assert float(factors['M_uud']) < 0.97  # most of it on the fin moment
    turned = accelerations(model, 7.0) + attributed.disturbance - accelerations(truth, 7.0)
    constant = accelerations(nominal, 7.0) + d - accelerations(truth, 7.0)
    assert abs(turned[2]) < 0.6 * abs(constant[2])
    # nothing to attribute, or a state that is not a number: the request as it was
    still = replace(request, disturbance=(0.0, 0.0, 0.0))
    assert attribute_disturbance(still, x, 0.0) == still
    assert attribute_disturbance(request, np.full(6, np.nan), 0.0) == request


def test_the_state_filter_estimates_the_constants_so_the_fin_s_share_turns_with_the_fin():
    # REMUS with 10 % less fin moment, flown 30 s with a varying fin through the default noise.
    # The filter that estimates every uncertain constant puts most of the error on the fin
    # moment, so at +7 deg (the fin's other sign, never flown) its model predicts q' twice as
    # well as the nominal model plus the same disturbance, which keeps the sign it had
    model = make_model('remus100')
    truth = model.with_constants(['M_uud*0.9'])
    sensor = SensorModel(noise=DEFAULT_NOISE, seed=0)
    true, _, _, state_filter = filter_flight(
        truth,
        model,
        sensor,
        seconds=30.0,
        disturbance_noise=(0.01,) * 3,
        current_noise=1e-2,
        constants=model.uncertain_constants(),
    )
    entries = state_filter.estimated_constants()
    assert len(entries) == len(model.uncertain_constants())
    factors = {name: float(f) for name, f in (entry.split('*') for entry in entries)}
    assert factors['M_uud'] < 0.97 and abs(factors['Z_uud'] - 1.0) < 0.02
    x, d = true[-1], state_filter.disturbance
    estimated = model.with_constants(entries)

    def pitch_acceleration(m, fin_deg):
        return m.dynamics(x[None, :], math.radians(fin_deg))[0][2]

    turned = pitch_acceleration(estimated, 7.0) + d[2] - pitch_acceleration(truth, 7.0)
    constant = pitch_acceleration(model, 7.0) + d[2] - pitch_acceleration(truth, 7.0)
    assert abs(turned) < 0.6 * abs(constant)
    # a replan plans on those constants and the disturbance the filter leaves, not attributed
    request = remus_request(x)
    planned = with_filter_estimate(request, state_filter, attribute=True)
    assert planned.constants == entries
    assert planned.disturbance == pytest.approx(tuple(d))
    assert planned.current == pytest.approx(state_filter.current)


def test_which_filters_estimate_the_constants_and_bad_settings():
    assert estimates_constants('remus100') and estimates_constants('remus100', 'auto')
    assert estimates_constants('paper') and not estimates_constants('paper', 'off')
    assert not estimates_constants('remus100', False) and not estimates_constants(
        'remus100', 'off'
    )
    with pytest.raises(ValueError, match='estimate_constants'):
        estimates_constants('paper', 'sometimes')
    with pytest.raises(ValueError, match='estimate_constants'):
        GuidanceSettings(estimate_constants='sometimes')
    model = make_model('paper')
    assert StateFilter(model).estimated_constants() == ()
    assert StateFilter.offset_free(model, (0.02,) * 6, 0.01, 0.0, True).n_constants == 25
    with pytest.raises(ValueError, match='uncertain constants of paper'):
        StateFilter(model, constants=('c3', 'mass'))
    with pytest.raises(ValueError, match='constants_spread'):
        StateFilter(model, constants=('c3',), constants_spread=0.0)
