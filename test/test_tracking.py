"""The pid_node controller across replans (no ROS)."""

from auv_bangbang.tracking import PitchTracker, TrackerSettings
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
