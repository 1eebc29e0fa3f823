"""The mission monitor (no ROS): how and when a surfacing mission ends, and its feedback."""

import math

from auv_bangbang.guidance.monitor import MissionMonitor, OUTCOMES
import numpy as np
import pytest


def state(depth, pitch_deg):
    return np.array([1.5, 0.0, 0.0, math.radians(pitch_deg), 0.0, depth])


def monitor(**changes):
    values = {'stamp': 100.0, 'planned_surfacing': 130.0, 'target_pitch_deg': 10.0, 'clock': 0.0}
    return MissionMonitor(**{**values, **changes})


def test_outcome_codes_are_the_surface_action_result_constants():
    from auv_bangbang_interfaces.action import Surface

    names = [n.upper().replace(' ', '_') for n in OUTCOMES]
    assert [getattr(Surface.Result, n) for n in names] == list(range(len(OUTCOMES)))


def test_surfacing_within_the_tolerance_succeeds_and_outside_is_off_target():
    m = monitor()
    assert m.measured(110.0, state(20.0, 25.0), 1.0) is None
    ok = m.measured(129.95, state(-0.01, 11.5), 2.0)
    assert ok.code == 'surfaced' and ok.succeeded and ok.surfaced
    assert ok.surfacing_time == pytest.approx(29.95) and ok.pitch_at_surface_deg == 11.5
    off = monitor().measured(129.95, state(0.0, 7.5), 2.0)
    assert off.code == 'off target' and off.surfaced and not off.succeeded
    assert '-2.50 deg from the target' in off.text


def test_divergence_and_non_finite_odometry():
    assert monitor().measured(105.0, state(30.0, -61.0), 1.0).code == 'diverged'
    assert monitor().measured(105.0, state(math.nan, 5.0), 1.0).code == 'diverged'


def test_the_give_up_time_follows_the_plan_in_force():
    m = monitor()  # 30 s planned: gives up 2 * 30 + 10 s after the start
    assert m.give_up == pytest.approx(170.0)
    assert m.measured(169.0, state(3.0, 10.0), 1.0) is None
    m.plan_in_force(150.0)  # a replan surfaces 20 s later
    assert m.give_up == pytest.approx(210.0)
    assert m.measured(200.0, state(3.0, 10.0), 1.0) is None
    timed_out = m.measured(210.05, state(3.0, 10.0), 1.0)
    assert timed_out.code == 'timed out' and 'surfaces at 50.0 s' in timed_out.text
    m.plan_in_force(110.0)  # an earlier surfacing does not shorten the first plan's time
    assert m.give_up == pytest.approx(170.0)


def test_odometry_lost_after_its_timeout_on_the_host_clock():
    m = monitor(odom_timeout=3.0)
    assert m.odometry_lost(2.9) is None
    assert m.odometry_lost(3.1).code == 'odometry lost'
    m.measured(101.0, state(40.0, 5.0), 3.2)
    assert m.odometry_lost(6.0) is None


def test_feedback_once_a_second_of_mission_time():
    m = monitor()
    due = []
    for k in range(0, 101):  # 20 Hz for 5 s
        t = 100.0 + 0.05 * k
        m.measured(t, state(40.0, 5.0), 0.0)
        if m.feedback_due():
            due.append(t)
    assert due == pytest.approx([100.0, 101.0, 102.0, 103.0, 104.0, 105.0])
    m.measured(108.5, state(40.0, 5.0), 0.0)  # a gap: one feedback, then on the whole seconds
    assert m.feedback_due() and not m.feedback_due()
    m.measured(109.0, state(40.0, 5.0), 0.0)
    assert m.feedback_due()


def test_bad_settings_are_refused():
    with pytest.raises(ValueError):
        monitor(target_pitch_deg=math.nan)
    with pytest.raises(ValueError):
        monitor(give_up_factor=0.5)
