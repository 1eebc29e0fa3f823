"""The pid_node controller across replans (no ROS)."""

from dataclasses import replace

from auv_bangbang.control.pid import held_fin
from auv_bangbang.control.tracking import PitchTracker, TrackerSettings
import numpy as np
import pytest


def test_a_replan_stamped_in_the_past_is_followed_from_its_own_instant_without_a_reset():
    tracker = PitchTracker(TrackerSettings(mode='pid', kp=-1.0, ki=-0.5))
    tracker.set_plan(0.0, [0.0, 10.0], [0.0, 0.1])
    for k in range(5):  # track the first plan for a while, a standing error builds the integral
        t = 3.8 + 0.05 * k
        tracker.measured(t, 0.0, 20.0)
        tracker.control(t)
    integral = tracker.pid.integral
    assert tracker.state == 'tracking' and integral > 0
    # a replan from the odometry at t = 3.0 arrives at t = 4.0: it is in force from t = 3.0
    assert tracker.set_plan(3.0, [0.0, 10.0], [0.0, 0.2])
    tracker.measured(4.05, 0.0, 20.0)
    tracker.control(4.05)
    assert tracker.error == pytest.approx(0.2 * 1.05 / 10.0)  # tau = 4.05 - 3.0, not 0
    # the controller's memory carries over: no kick from a reset integral
    assert tracker.state == 'tracking'
    assert tracker.pid.integral == pytest.approx(integral + 0.05 * tracker.error, rel=1e-6)


def _command(tracker, t):
    tracker.measured(t, 0.0, 20.0)
    return tracker.control(t)


def test_a_switch_inside_a_hold_is_fed_forward_by_its_impulse():
    settings = TrackerSettings(mode='feedforward', control_rate=20.0)
    tracker = PitchTracker(settings)
    tracker.set_plan(0.0, [0.0, 10.0], [0.0, 0.1])
    tracker.set_schedule(0.0, [0.0, 4.01], [-0.1, 0.1])
    assert _command(tracker, 3.90) == -0.1  # the whole hold before the switch: the fin itself
    # the hold [4.00, 4.05] s holds -0.1 for 0.01 s and +0.1 for 0.04 s
    assert _command(tracker, 4.00) == pytest.approx((0.01 * -0.1 + 0.04 * 0.1) / 0.05)
    assert _command(tracker, 4.05) == 0.1
    # sampled at the command instant instead, the switch waits for the next command
    sampled = PitchTracker(replace(settings, average_feedforward=False))
    sampled.set_plan(0.0, [0.0, 10.0], [0.0, 0.1])
    sampled.set_schedule(0.0, [0.0, 4.01], [-0.1, 0.1])
    assert _command(sampled, 4.00) == -0.1


def test_held_fin_is_the_mean_of_the_schedule_over_each_hold():
    starts, fins = np.array([0.0, 1.0, 1.02, 1.04]), np.array([1.0, -1.0, 0.5, 2.0])
    t = np.array([-0.5, 0.5, 0.99, 1.0, 1.01])
    held = held_fin(starts, fins, t, 0.05)
    # before the first start the first fin holds; a hold over three steps averages them
    expected = [1.0, 1.0, (0.01 * 1.0 + 0.02 * -1.0 + 0.02 * 0.5) / 0.05]
    expected += [(0.02 * -1.0 + 0.02 * 0.5 + 0.01 * 2.0) / 0.05]
    expected += [(0.01 * -1.0 + 0.02 * 0.5 + 0.02 * 2.0) / 0.05]
    np.testing.assert_allclose(held, expected, rtol=1e-12)
    assert held[1] == 1.0  # within one step: exactly its fin


def _filtered_run(tau, noise=0.0, with_rate=True, seed=0):
    """Fly the tracker's pitch filter over 20 s of a 0.2 rad, 0.3 rad/s sine at 20 Hz."""
    rng = np.random.default_rng(seed)
    tracker = PitchTracker(TrackerSettings(pitch_filter_tau=tau))
    t = np.arange(0.0, 20.0, 0.05)
    truth = 0.2 * np.sin(0.3 * t)
    rate = 0.06 * np.cos(0.3 * t)
    seen = []
    for k in range(t.size):
        measured = truth[k] + noise * rng.standard_normal()
        tracker.measured(t[k], measured, 20.0, rate[k] if with_rate else None)
        seen.append(tracker.theta)
    return truth, np.array(seen)


def test_the_pitch_filter_is_the_measured_pitch_without_noise_and_quieter_with_it():
    truth, seen = _filtered_run(0.5)
    np.testing.assert_allclose(seen, truth, atol=1e-6)  # no lag: the rate carries the motion
    noise = np.radians(0.2)
    _, raw = _filtered_run(0.0, noise)
    _, filtered = _filtered_run(0.5, noise)
    raw_error, filtered_error = np.std(raw - truth), np.std(filtered[40:] - truth[40:])
    assert raw_error == pytest.approx(noise, rel=0.15)
    # white noise through a first-order blend of 0.5 s at 20 Hz: sqrt(dt / (2 tau)) of it
    assert filtered_error < noise / 3.5
    # without a rate it is a low-pass filter: it lags the sine
    _, lagging = _filtered_run(0.5, with_rate=False)
    assert np.max(np.abs(lagging - truth)) > 0.02


def test_the_pitch_filter_restarts_after_a_gap_or_a_stamp_back_and_refuses_bad_input():
    tracker = PitchTracker(TrackerSettings(pitch_filter_tau=1.0, odom_timeout=0.5))
    tracker.measured(0.0, 0.1, 20.0, 0.0)
    tracker.measured(0.05, 0.2, 20.0, 0.0)
    assert tracker.theta == pytest.approx(0.1 + 0.1 * 0.05 / 1.05)
    assert tracker.measured_theta == 0.2
    tracker.measured(0.05, 0.3, 20.0, 0.0)  # the same instant again: nothing new to blend
    assert tracker.theta == pytest.approx(0.1 + 0.1 * 0.05 / 1.05)
    tracker.measured(1.0, 0.4, 20.0, 0.0)  # after 0.95 s of silence: the measurement itself
    assert tracker.theta == 0.4
    tracker.measured(0.9, 0.5, 20.0, 0.0)  # a stamp that goes back
    assert tracker.theta == 0.5
    with pytest.raises(ValueError, match='pitch rate'):
        tracker.measured(1.0, 0.5, 20.0, float('nan'))
    with pytest.raises(ValueError, match='pitch_filter_tau'):
        TrackerSettings(pitch_filter_tau=-1.0)
