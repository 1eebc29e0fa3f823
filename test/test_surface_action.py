"""
The Surface action and the managed nodes, over topics, every node a process.

A goal flies to SUCCEEDED with feedback every second, which even a client that spins late
gets whole; a cancel ends CANCELED with the fin idle within one control period and no plan
after it; goals on an unconfigured, inactive or busy node and goals with hostile targets are
rejected with a reason, and the node keeps serving; the lifecycle transitions go through the
standard lifecycle_msgs services.
"""

import math
import time

from action_msgs.msg import GoalStatus
from auv_bangbang.ros.convert import pose_of, seconds
from auv_bangbang.ros.probe import LATCHED
from auv_bangbang.tools.mission import Mission
from auv_bangbang_interfaces.action import Surface
from diagnostic_msgs.msg import DiagnosticArray
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from nav_msgs.msg import Path
from nav_msgs.srv import GetPlan
import numpy as np
import pytest
from std_msgs.msg import Float64


STARTUP = 60.0
CONTROL_PERIOD = 0.05  # s: pid_node's control_rate, 20 Hz


def surface_status(diagnostics, since=0):
    return [
        s
        for m in diagnostics[since:]
        for s in m.status
        if s.name == 'auv_bangbang: planner_node surface'
    ]


def test_a_goal_flies_to_succeeded_with_feedback_every_second(tmp_path):
    with Mission('paper', 50.0, rtf=10.0, log_dir=str(tmp_path)) as mission:
        mission.surface()
        mission.go()
        status, result = mission.wait_result(2.0 * mission.planned_t_f + 10.0)
        summary = mission.summary()
    assert status == GoalStatus.STATUS_SUCCEEDED, result.reason_text
    assert result.reason == Surface.Result.SURFACED and result.surfaced
    # within today's tolerances: 2 deg of the target pitch, 5 % of the plan in force's time
    assert abs(result.surface_pitch_deg - 10.0) <= 2.0
    assert abs(result.surfacing_time - result.final_planned_time) <= 0.05 * result.planned_time
    assert result.planned_time == pytest.approx(mission.planned_t_f, abs=1e-6)
    # the action's surfacing (the first odometry at the surface, 20 Hz) is the simulator's
    assert result.surfacing_time == pytest.approx(summary.values['surfacing_time'], abs=0.06)
    assert result.replans > 0  # closed_loop replans every second
    # feedback at 1 Hz of simulated time, from the plan's start, up to the surfacing
    stamps = np.array([seconds(f.stamp) for f in mission.feedback]) - mission.plan_stamp
    assert stamps.size >= math.floor(result.surfacing_time) - 1
    assert np.allclose(np.diff(stamps), 1.0, atol=0.051)
    assert stamps[0] < 1.0 and stamps[-1] <= result.surfacing_time
    to_go = np.array([f.time_to_go for f in mission.feedback])
    assert np.all(np.diff(to_go) < 0) and to_go[0] == pytest.approx(result.planned_time, abs=0.1)
    depths = np.array([f.depth for f in mission.feedback])
    assert depths[0] == pytest.approx(50.0, abs=0.1) and depths[-1] < 5.0
    assert mission.feedback[-1].replans <= result.replans
    assert summary.values['action']['status'] == 'succeeded'
    assert summary.values['within_tolerance']


def test_a_client_that_spins_late_still_gets_every_feedback(tmp_path):
    # the client sleeps through the mission: its feedback, queued, comes with the result (rclpy
    # forgets a goal's feedback callback once the result is in; the probe's subscription not)
    with Mission('paper', 50.0, rtf=10.0, log_dir=str(tmp_path)) as mission:
        mission.surface()
        mission.go()
        time.sleep(mission.planned_t_f * 1.2 / 10.0 + 2.0)
        status, result = mission.wait_result(2.0 * mission.planned_t_f + 10.0)
    assert status == GoalStatus.STATUS_SUCCEEDED, result.reason_text
    stamps = np.array([seconds(f.stamp) for f in mission.feedback]) - mission.plan_stamp
    assert stamps.size >= math.floor(result.surfacing_time) - 1 > 15
    assert np.allclose(np.diff(stamps), 1.0, atol=0.051) and stamps[0] < 1.0


def test_a_goal_with_its_own_target_and_preset(tmp_path):
    goal = Surface.Goal(guidance='open_loop')  # plan once, whatever the node's guidance
    goal.target.header.frame_id = 'odom_ned'
    goal.target.pose = pose_of(0.0, 0.0, math.radians(12.0))
    with Mission('paper', 50.0, rtf=10.0, log_dir=str(tmp_path)) as mission:
        mission.surface(goal)
        mission.go()
        status, result = mission.wait_result(2.0 * mission.planned_t_f + 10.0)
        replans = [
            s for m in mission.diagnostics for s in m.status if s.name.endswith('receding horizon')
        ]
    assert status == GoalStatus.STATUS_SUCCEEDED, result.reason_text
    assert abs(result.surface_pitch_deg - 12.0) <= 2.0
    assert result.replans == 0 and not replans  # the goal's preset: no receding horizon
    assert result.final_planned_time == pytest.approx(result.planned_time)
    assert mission.feedback and all(f.replans == 0 for f in mission.feedback)


def test_cancel_mid_mission_idles_the_fin_and_publishes_no_plan_after_it(tmp_path):
    with Mission('paper', 50.0, rtf=2.0, log_dir=str(tmp_path)) as mission:
        mission.surface()
        mission.go()
        probe = mission.probe
        assert probe.spin_until(
            lambda: mission.feedback and seconds(mission.feedback[-1].stamp) >= 3.0, 60.0
        )
        paths = len(mission.paths)
        answer = probe.cancel(mission.goal)
        assert answer.return_code == 0 and len(answer.goals_canceling) == 1
        status, result = probe.result(mission.goal, 30.0)
        probe.spin_for(3.0)  # replans would come every second
        after = mission.paths[paths:]
        states = np.array([m.data for m in mission.states])
        replans = [
            s.message
            for m in mission.diagnostics
            for s in m.status
            if s.name.endswith('receding horizon')
        ]
    assert status == GoalStatus.STATUS_CANCELED
    assert result.reason == Surface.Result.CANCELED and not result.surfaced
    assert result.reason_text == 'canceled by the client'
    # the plan is withdrawn (an empty path), and no plan comes after it
    withdrawn = [i for i, p in enumerate(after) if not p.poses]
    assert withdrawn, [len(p.poses) for p in after]
    first = withdrawn[0]
    assert not any(p.poses for p in after[first:])
    t_cancel = seconds(after[withdrawn[0]].header.stamp)
    # the fin is commanded idle (0) within one control period of the withdrawal, and stays
    later = states[states[:, 0] >= t_cancel + CONTROL_PERIOD - 1e-6]
    assert later.shape[0] > 20  # (the vehicle keeps drifting, simulated)
    assert np.all(later[:, 8] == 0.0), later[:5, 8]
    before = states[(states[:, 0] < t_cancel) & (states[:, 0] > t_cancel - 1.0)]
    assert np.all(np.abs(before[:, 8]) > 0.1)  # it was flying the -7 deg arc
    assert not any(f'at t = {t:.2f}' in m for m in replans for t in later[:, 0])


def call_transition(probe, node, transition_id):
    return probe.call(
        ChangeState,
        f'/{node}/change_state',
        ChangeState.Request(transition=Transition(id=transition_id)),
        timeout=60.0,
        wait_service=STARTUP,
    ).success


def lifecycle_state(probe, node):
    return probe.call(
        GetState, f'/{node}/get_state', GetState.Request(), wait_service=STARTUP
    ).current_state.id


def test_managed_planner_rejects_goals_until_active_and_aborts_on_deactivate(launch, probe):
    diagnostics = probe.subscribe('/diagnostics', DiagnosticArray)
    paths = probe.subscribe('/auv/plan/path', Path, LATCHED)
    launch('sim_node', start_paused=True)
    launch('planner_node', autostart=False)
    assert lifecycle_state(probe, 'planner_node') == State.PRIMARY_STATE_UNCONFIGURED
    handle = probe.send_goal(Surface, '/auv/surface', Surface.Goal(), timeout=STARTUP)
    assert not handle.accepted
    assert probe.spin_until(lambda: surface_status(diagnostics), 5.0)
    assert 'unconfigured' in surface_status(diagnostics)[-1].message

    assert call_transition(probe, 'planner_node', Transition.TRANSITION_CONFIGURE)
    assert lifecycle_state(probe, 'planner_node') == State.PRIMARY_STATE_INACTIVE
    seen = len(diagnostics)
    assert not probe.send_goal(Surface, '/auv/surface', Surface.Goal()).accepted
    assert probe.spin_until(lambda: surface_status(diagnostics, seen), 5.0)
    assert 'inactive' in surface_status(diagnostics, seen)[-1].message
    # an inactive planner answers GetPlan with no plan, and publishes nothing
    response = probe.call(
        GetPlan, '/auv/plan_surfacing', GetPlan.Request(), timeout=30.0, resend_every=10.0
    )
    assert not response.plan.poses

    assert call_transition(probe, 'planner_node', Transition.TRANSITION_ACTIVATE)
    assert lifecycle_state(probe, 'planner_node') == State.PRIMARY_STATE_ACTIVE
    feedback = []
    handle = probe.send_goal(Surface, '/auv/surface', Surface.Goal(), feedback)
    assert handle.accepted
    assert probe.spin_until(lambda: any(p.poses for p in paths), 60.0)  # planned (paused)
    # one goal at a time: a second one is rejected while the first flies
    seen = len(diagnostics)
    assert not probe.send_goal(Surface, '/auv/surface', Surface.Goal()).accepted
    assert probe.spin_until(lambda: surface_status(diagnostics, seen), 5.0)
    assert 'cancel it first' in surface_status(diagnostics, seen)[-1].message

    assert call_transition(probe, 'planner_node', Transition.TRANSITION_DEACTIVATE)
    status, result = probe.result(handle, 30.0)
    assert status == GoalStatus.STATUS_ABORTED
    assert result.reason == Surface.Result.ABORTED and 'deactivated' in result.reason_text
    assert probe.spin_until(lambda: not paths[-1].poses, 5.0)  # its plan withdrawn
    assert call_transition(probe, 'planner_node', Transition.TRANSITION_CLEANUP)
    assert lifecycle_state(probe, 'planner_node') == State.PRIMARY_STATE_UNCONFIGURED
    assert call_transition(probe, 'planner_node', Transition.TRANSITION_UNCONFIGURED_SHUTDOWN)
    assert lifecycle_state(probe, 'planner_node') == State.PRIMARY_STATE_FINALIZED


def test_managed_pid_node_commands_only_while_active(launch, probe):
    fins = probe.subscribe('/auv/fin_cmd', Float64)
    launch('pid_node', autostart=False, idle_fin_deg=2.0, use_sim_time=False)
    assert lifecycle_state(probe, 'pid_node') == State.PRIMARY_STATE_UNCONFIGURED
    assert call_transition(probe, 'pid_node', Transition.TRANSITION_CONFIGURE)
    probe.spin_for(1.0)
    assert not fins  # configured, not active: silent
    assert call_transition(probe, 'pid_node', Transition.TRANSITION_ACTIVATE)
    assert probe.spin_until(lambda: len(fins) >= 5, 10.0)  # the idle fin, at the timer
    assert fins[-1].data == pytest.approx(math.radians(2.0))
    assert call_transition(probe, 'pid_node', Transition.TRANSITION_DEACTIVATE)
    probe.spin_for(0.3)
    count = len(fins)
    assert fins[-1].data == pytest.approx(math.radians(2.0))  # its last command: idle
    probe.spin_for(1.0)
    assert len(fins) == count  # and then nothing
    assert lifecycle_state(probe, 'pid_node') == State.PRIMARY_STATE_INACTIVE
    assert call_transition(probe, 'pid_node', Transition.TRANSITION_CLEANUP)
    assert lifecycle_state(probe, 'pid_node') == State.PRIMARY_STATE_UNCONFIGURED


def hostile_goals():
    nan_target = Surface.Goal()
    nan_target.target.header.frame_id = 'odom_ned'
    nan_target.target.pose = pose_of(0.0, math.nan, math.radians(10.0))
    above = Surface.Goal()
    above.target.header.frame_id = 'odom_ned'
    above.target.pose = pose_of(0.0, -5.0, math.radians(10.0))
    wrong_frame = Surface.Goal()
    wrong_frame.target.header.frame_id = 'map'
    return [
        (nan_target, 'non-finite'),
        (above, 'target'),
        (wrong_frame, "'map'"),
        (Surface.Goal(guidance='bold'), 'bold'),
        (Surface.Goal(max_pitch_deg=math.nan), 'finite'),
        (Surface.Goal(max_pitch_deg=95.0), 'pitch bound'),
    ]


def test_hostile_goals_are_rejected_with_a_reason_and_the_node_keeps_serving(launch, probe):
    diagnostics = probe.subscribe('/diagnostics', DiagnosticArray)
    launch('sim_node', start_paused=True)
    launch('planner_node')
    assert probe.spin_until(lambda: probe.node.count_publishers('/auv/odom') > 0, STARTUP)
    # (odometry seen; a request is safe to repeat, and a dropped answer is sent again)
    probe.call(GetPlan, '/auv/plan_surfacing', GetPlan.Request(), timeout=60.0, resend_every=10.0)
    for goal, reason in hostile_goals():
        seen = len(diagnostics)
        handle = probe.send_goal(Surface, '/auv/surface', goal, timeout=STARTUP)
        assert not handle.accepted, reason
        assert probe.spin_until(lambda: surface_status(diagnostics, seen), 5.0)
        message = surface_status(diagnostics, seen)[-1].message
        assert message.startswith('goal rejected') and reason in message, message
    # still serving: a plan, and a goal that is accepted and canceled
    plan = probe.call(
        GetPlan, '/auv/plan_surfacing', GetPlan.Request(), timeout=60.0, resend_every=10.0
    ).plan
    assert len(plan.poses) > 2
    handle = probe.send_goal(Surface, '/auv/surface', Surface.Goal())
    assert handle.accepted
    probe.cancel(handle)
    status, result = probe.result(handle, 30.0)
    assert status == GoalStatus.STATUS_CANCELED and result.reason == Surface.Result.CANCELED
