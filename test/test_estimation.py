"""The disturbance observer: what the vehicle does that its model does not (no ROS)."""

import math

from auv_bangbang.auv_models import make_model
from auv_bangbang.estimation import DisturbanceEstimator
from auv_bangbang.vehicle import DEFAULT_NOISE, SensorModel, TruthSimulator
import numpy as np
import pytest


def fly(truth, model, seconds=4.0, sensor=None, window=3.0):
    """Fly ``truth`` with a varying fin, feeding an observer of ``model`` at 20 Hz."""
    sim = TruthSimulator(truth, 0.005, sensor or SensorModel())
    observer = DisturbanceEstimator(model, window=window)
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
