"""End-to-end missions: every node a separate process, everything over topics and services."""

import json
import math

from auv_bangbang.ros.convert import pose_of, schedule_of, seconds
from auv_bangbang.ros.launcher import NodeProcess
from auv_bangbang.ros.probe import RosProbe
from auv_bangbang.tools.cli import main as cli_main
from auv_bangbang.tools.mission import Mission
from auv_bangbang.vehicle.models import make_model
from conftest import CONFIG
from diagnostic_msgs.msg import DiagnosticStatus
from nav_msgs.msg import Odometry
from nav_msgs.srv import GetPlan
import numpy as np
import pytest


def check_surfaced(summary, planned_t_f=None):
    v = summary.values
    assert v['surfaced'], v
    assert v['pitch_at_surface_deg'] == pytest.approx(10.0, abs=2.0)
    assert v['surfacing_time'] == pytest.approx(planned_t_f or v['planned_t_f'], rel=0.05)


def schedule_travel_deg(schedule) -> float:
    """Return a plan's fin schedule's own travel (deg): its sum of |change| from neutral."""
    _, fins = schedule_of(schedule)
    return float(np.degrees(np.sum(np.abs(np.diff(np.concatenate([[0.0], fins]))))))


# the paper model's full mission is the demo test below
@pytest.mark.parametrize(
    'guidance, t_f, planner',
    [
        ('open_loop', 63.595, {'max_pitch_deg': 0.0}),
        ('open_loop', 71.658, {}),
        ('closed_loop', 71.658, {}),
    ],
    ids=['remus100-open_loop-unbounded', 'remus100-open_loop', 'remus100-closed_loop'],
)
def test_full_mission(tmp_path, guidance, t_f, planner):
    # (the unbounded plan ends on a 4-s arc at the fin limit that pitches the nose down 40 deg:
    # flown open loop through the servo, whose lag no plan accounts for yet, it arrives 3 deg
    # flat, so that case flies an ideal fin)
    sim = {'fin_time_constant': 0.0} if planner else {}
    # REMUS with its 0.1 s fin servo (sim_node's default for the model); closed_loop at 2x, as
    # the demo flies it: a replan takes 20-200 ms of wall time, which at 10x is up to 2 s of
    # mission time flown on the plan it replaces (the fin then travelled 202 deg; a vehicle
    # flies at 1x)
    with Mission(
        'remus100',
        50.0,
        rtf=10.0 if guidance == 'open_loop' else 2.0,
        log_dir=str(tmp_path),
        planner_parameters=planner,
        guidance=guidance,
        sim_parameters=sim,
    ) as mission:
        mission.plan()
        if guidance == 'open_loop':  # the paper's scheme: a PID tuned on the plan
            mission.tune(seed=0)
        mission.go()
        assert mission.wait_surfaced(sim_timeout=1.5 * mission.planned_t_f + 10)
        summary = mission.summary()
        replans = replan_statuses(mission)
        own = schedule_travel_deg(mission.schedules[0])
    v = summary.values
    assert v['first_planned_t_f'] == pytest.approx(t_f, abs=0.01)
    check_surfaced(summary)
    assert v['max_abs_pitch_error_deg'] < 2.0
    # through the servo, the actual fin travels at most half as much again as the plan's own
    # schedule (a PID tuned without the servo in its loop chattered over 1000 deg through it);
    # closed_loop's replans plan the last arc 3 deg inside the fin limit, so it may travel less
    if not sim:
        assert 0.8 * own < v['fin_travel_deg'] <= 1.5 * own
    if guidance == 'open_loop':
        assert not replans and v['plans_in_force'] == 1
        assert v['planned_t_f'] == pytest.approx(t_f, abs=0.01)
    else:  # a replan every second of the flight, each from the filtered state
        assert len(replans) >= 0.5 * t_f and all(r['start_filtered'] == 'True' for r in replans)
        assert v['plans_in_force'] > 0.5 * t_f
    if not planner:  # REMUS's default 30-deg bound: the hold arc, flown by the PID on its
        # dense fin steps, is one arc
        assert v['planned_switch_times'] == pytest.approx([69.369], abs=0.01)
    for node in mission.nodes.values():
        assert not node.running  # stopped cleanly
        assert node.returncode == 0, node.log()


def test_replanning_mid_mission(tmp_path):
    with Mission('paper', 50.0, rtf=4.0, log_dir=str(tmp_path), guidance='open_loop') as mission:
        first = mission.plan()
        mission.tune(seed=0)
        mission.go()
        assert mission.probe.spin_until(
            lambda: mission.last_state()[0] - mission.plan_stamp > 6.0, 30.0
        )
        second = mission.plan()  # from the live state, while the vehicle climbs
        assert seconds(second.header.stamp) > seconds(first.header.stamp) + 5.0
        assert second.poses[0].pose.position.z < 47.0  # it starts where the vehicle is now
        assert mission.wait_surfaced(sim_timeout=30.0)
        summary = mission.summary()
        pid_log = mission.nodes['pid_node'].log()
    assert 'new:' in pid_log  # the PID switched to the second plan
    # judged against the first plan's schedule: the vehicle still surfaces on time and level
    planned_end = seconds(first.poses[-1].header.stamp)
    surfacing = summary.values['surfacing_time'] + mission.plan_stamp
    assert summary.values['surfaced'] and surfacing == pytest.approx(planned_end, abs=0.05 * 21.87)
    assert summary.values['pitch_at_surface_deg'] == pytest.approx(10.0, abs=2.0)


def test_planner_killed_and_restarted_mid_mission(tmp_path):
    with Mission('paper', 50.0, rtf=4.0, log_dir=str(tmp_path), guidance='open_loop') as mission:
        mission.plan()
        mission.tune(seed=0)
        mission.go()
        assert mission.probe.spin_until(
            lambda: mission.last_state()[0] - mission.plan_stamp > 4.0, 30.0
        )
        dead = mission.probe.servers('/auv/plan_surfacing')
        mission.nodes['planner_node'].kill()
        restarted = mission.start_node('planner_node')
        assert mission.wait_surfaced(sim_timeout=40.0)  # the PID keeps tracking the latched plan
        summary = mission.summary()
        # (the dead planner's service lingers in the graph: wait for the new one's)
        assert mission.probe.spin_until(
            lambda: mission.probe.servers('/auv/plan_surfacing') - dead, 60.0
        )
        request = GetPlan.Request()
        request.start.header.frame_id = 'odom_ned'
        request.start.pose = pose_of(0.0, 50.0, 0.0)
        answer = mission.probe.call(
            GetPlan, '/auv/plan_surfacing', request, timeout=60, wait_service=90, resend_every=5.0
        )
        assert len(answer.plan.poses) > 100 and restarted.running  # and the new planner serves
    check_surfaced(summary)


def test_two_runs_on_separate_domains_do_not_see_each_other(tmp_path):
    from domain_coordinator import domain_id

    with domain_id() as first, domain_id() as second:
        assert first != second
        nodes = [
            NodeProcess(
                'sim_node',
                d,
                [CONFIG],
                {'start_depth': depth, 'start_paused': True},
                log_dir=str(tmp_path),
            ).start()
            for d, depth in ((first, 30.0), (second, 70.0))
        ]
        try:
            for d, depth in ((first, 30.0), (second, 70.0)):
                with RosProbe(d) as probe:
                    odom = probe.subscribe('/auv/odom', Odometry)
                    assert probe.spin_until(lambda: len(odom) > 5, 30.0)
                    probe.spin_for(0.5)
                    assert probe.node.count_publishers('/auv/odom') == 1
                    assert {m.pose.pose.position.z for m in odom} == {depth}
        finally:
            for node in nodes:
                node.stop()


def test_demo_command_writes_its_outputs(tmp_path, capsys):
    out = tmp_path / 'demo'
    assert cli_main(['demo', '--out', str(out)]) == 0
    printed = capsys.readouterr().out
    assert 'mission summary' in printed and 'surfaced within tolerance    yes' in printed
    summary = json.loads((out / 'summary.json').read_text())
    for key in (
        'surfaced',
        'planned_t_f',
        'surfacing_time',
        'pitch_at_surface_deg',
        'max_abs_pitch_error_deg',
        'solve_time',
    ):
        assert key in summary
    assert summary['surfaced'] and math.isfinite(summary['solve_time'])
    # the paper model's mission, the default guidance (closed_loop, replanning every second):
    # surfaced within 2 deg of 10 deg and within 5 % of the planned t_f
    assert summary['guidance'] == 'closed_loop' and summary['plans_in_force'] > 10
    assert summary['first_planned_t_f'] == pytest.approx(21.8674, abs=1e-3)
    # (the switch led: 1-1.5 % later than the first plan, its early switch corrected)
    assert summary['planned_t_f'] == pytest.approx(21.8674, rel=0.02)
    assert summary['pitch_at_surface_deg'] == pytest.approx(10.0, abs=2.0)
    assert summary['surfacing_time'] == pytest.approx(summary['planned_t_f'], rel=0.05)
    assert summary['within_tolerance'] and summary['max_abs_pitch_error_deg'] < 2.0
    # the vehicle is the model: its own optimum is the first plan; the learned model (the
    # disturbance the filter saw, none) plans within 1 % of it, reported after the result
    assert summary['vehicle_t_f'] == pytest.approx(21.8674, abs=1e-3)
    assert summary['surfacing_time_ratio'] == pytest.approx(
        summary['surfacing_time'] / summary['vehicle_t_f']
    )
    assert abs(summary['learned_error']) < 0.01
    assert summary['learned_t_f'] == pytest.approx(
        (1.0 + summary['learned_error']) * summary['vehicle_t_f'], rel=1e-9
    )
    assert "vehicle's own t* (s)" in printed
    assert "learned model's t* (s)" in printed
    # flown through the Surface action: its result, and a feedback a second
    action = summary['action']
    assert action['status'] == 'succeeded' and action['surfaced']
    assert action['surfacing_time'] == pytest.approx(summary['surfacing_time'], abs=0.06)
    assert action['feedback_messages'] >= math.floor(action['surfacing_time']) - 1
    assert 'Surface action               succeeded' in printed
    assert (out / 'mission.png').stat().st_size > 10_000
    rows = (out / 'run.csv').read_text().splitlines()
    assert rows[0].startswith('t_s,') and len(rows) > 100
    # the recording: every topic of the mission, decoded from the file's own schemas
    from test_recording import read_mcap

    by_topic = {}
    for topic, schema, record, msg in read_mcap(out / 'mission.mcap'):
        by_topic.setdefault(topic, []).append((schema, record, msg))
    for topic in (
        '/auv/odom',
        '/auv/fin_cmd',
        '/auv/joint_states',
        '/auv/plan/path',
        '/auv/plan/fin_schedule',
        '/diagnostics',
        '/auv/state',
        '/clock',
    ):
        assert by_topic.get(topic), topic
    odom = [(r.publish_time, m) for s, r, m in by_topic['/auv/odom']]
    assert by_topic['/auv/odom'][0][0] == 'nav_msgs/msg/Odometry'
    assert all(t == m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for t, m in odom)
    assert odom[-1][1].pose.pose.position.z == pytest.approx(0.0, abs=0.5)  # at the surface

    def stamp(t):
        return t.sec + t.nanosec * 1e-9

    # every plan in force, the first one's stamp the mission's start: the last plan ends at
    # the planned surfacing the summary reports
    paths = [m for _, _, m in by_topic['/auv/plan/path']]
    assert len(paths) == summary['plans_in_force']
    end = stamp(paths[-1].poses[-1].header.stamp) - stamp(paths[0].header.stamp)
    assert end == pytest.approx(summary['planned_t_f'], abs=1e-6)
    assert len(by_topic['/auv/fin_cmd']) > 100
    assert any('sim_node' in s.name for _, _, m in by_topic['/diagnostics'] for s in m.status)
    assert cli_main(['demo', '--rtf', '0']) == 2


# one ROS mission per campaign setting (uncertainty 0.1, current 0.05 m/s, default noise): the
# offline loop of `auv-bangbang montecarlo` and the three nodes fly the same mission
CAMPAIGN_TRACKERS = {
    'paper': {
        'mode': 'feedforward_pid',
        'kp': -857.64,
        'ki': -160.60,
        'kd': -64.28,
        'reference_rate': True,
    },
    'remus100': {
        'mode': 'feedforward_pid',
        'kp': -410.6,
        'ki': -136.9,
        'kd': 0.0,
        'reference_rate': False,
    },
}


@pytest.mark.parametrize('model', ['paper', 'remus100'])
def test_ros_mission_agrees_with_the_offline_campaign_loop(tmp_path, model):
    from dataclasses import replace

    from auv_bangbang.control.tracking import TrackerSettings
    from auv_bangbang.guidance.offline import fly_mission, MissionSetup
    from auv_bangbang.guidance.presets import guidance_settings
    from auv_bangbang.tools.campaign import CampaignConfig, draw_runs, NOISE_LEVELS
    from auv_bangbang.vehicle.models import make_model
    from auv_bangbang.vehicle.truth import SensorModel

    config = CampaignConfig(
        model=model, runs=8, seed=0, uncertainty=0.1, current=0.05, noise='default'
    )
    # (REMUS unbounded, as the gains were tuned)
    base = MissionSetup(
        model=model,
        tracker=TrackerSettings(**CAMPAIGN_TRACKERS[model]),
        max_pitch_deg=0.0,
        guidance=guidance_settings('open_loop'),
    )
    for draw in draw_runs(
        config, make_model(model).uncertain_constants()
    ):  # the first draw that surfaces
        setup = replace(
            base,
            truth_constants=draw.truth_constants,
            current=(0.0, draw.current_down),
            sensor=SensorModel(noise=NOISE_LEVELS['default'], seed=draw.noise_seed),
        )
        offline = fly_mission(setup)
        if offline['surfaced']:
            break
    assert offline['surfaced'], 'no draw of the first 8 surfaces open loop'
    sim = {
        'truth_constants': list(draw.truth_constants),
        'current': [0.0, draw.current_down],
        'odom_noise': list(NOISE_LEVELS['default']),
        'noise_seed': draw.noise_seed,
    }
    with Mission(
        model,
        50.0,
        rtf=10.0,
        mode='feedforward_pid',
        log_dir=str(tmp_path),
        sim_parameters=sim,
        planner_parameters={'max_pitch_deg': 0.0},
        pid_parameters=CAMPAIGN_TRACKERS[model],
        guidance='open_loop',
    ) as mission:
        mission.plan()
        mission.go()
        assert mission.wait_surfaced(sim_timeout=2.0 * mission.planned_t_f + 10)
        summary = mission.summary()
    v = summary.values
    # the same flight to the digits the diagnostics carry (1e-4): a first step flown on the idle
    # fin, a step late, moved the paper run by 0.05 s and 0.11 deg
    assert v['planned_t_f'] == pytest.approx(offline['planned_t_f'], rel=1e-6)
    assert v['surfacing_time'] == pytest.approx(offline['surfacing_time'], abs=2e-3)
    assert v['pitch_at_surface_deg'] == pytest.approx(offline['pitch_at_surface_deg'], abs=0.01)


def replan_statuses(mission, since: int = 0):
    return [
        {'message': s.message, 'level': s.level, **{kv.key: kv.value for kv in s.values}}
        for m in mission.diagnostics[since:]
        for s in m.status
        if s.name == 'auv_bangbang: planner_node receding horizon'
    ]


def path_stamps(mission):
    return [seconds(p.header.stamp) for p in mission.paths]


def test_the_timer_driven_loop_surfaces_a_weak_vehicle_with_replanning(tmp_path):
    # the real loop: sim_node on its own timer (no lockstep), at 2x real time, pid_node on its
    # own 20 Hz timer (not on odometry), each replan landing a solve time late (twice the
    # mission time it takes at 1x, as a vehicle and demo --free-running --rtf 1 fly); the
    # default guidance, closed_loop. The REMUS with 10 % less fin moment on its default
    # 30-deg bound: hold-bang plans, the hold arc flown by the low-gain loop on the pitch; its
    # own optimum is 71.89 s (flown open loop it never surfaces)
    with Mission(
        'remus100',
        50.0,
        rtf=2.0,
        log_dir=str(tmp_path),
        sim_parameters={'truth_constants': ['M_uud=-5.535'], 'lockstep': False},
        pid_parameters={'control_on_odometry': False},
    ) as mission:
        mission.plan()
        mission.go()
        assert mission.wait_surfaced(sim_timeout=2.0 * mission.planned_t_f + 10)
        summary = mission.summary()
        pitch = np.degrees([m.data[4] for m in mission.states])  # [t, u, w, q, theta, x, z]
    replans = replan_statuses(mission)
    done = [r for r in replans if r['level'] == DiagnosticStatus.OK]
    assert len(done) >= 10, [r['message'] for r in replans]
    assert all('hold 30 deg' in r['controls'] for r in done[:5]), done
    assert all(float(r['solve_time']) > 0 and 't_f_shift' in r for r in done)
    stamps = path_stamps(mission)
    assert len(stamps) == summary.values['plans_in_force'] and np.all(np.diff(stamps) > 0)
    v = summary.values
    assert v['planned_t_f'] > v['first_planned_t_f'] + 0.1  # the weak vehicle's plans move out
    assert v['surfaced'] and v['first_planned_t_f'] == pytest.approx(71.658, abs=0.01)
    assert v['pitch_at_surface_deg'] == pytest.approx(10.0, abs=2.0)
    assert 71.89 <= v['surfacing_time'] <= 1.05 * 71.89
    assert pitch.max() < 31.0  # the bound, ridden (30.25 deg measured)


def test_planner_killed_while_replanning_and_asked_again_resumes(tmp_path):
    with Mission(
        'paper',
        50.0,
        rtf=1.5,
        log_dir=str(tmp_path),
        planner_parameters={'replan_freeze': 2.0},
    ) as mission:
        mission.plan()
        mission.go()
        assert mission.probe.spin_until(lambda: len(replan_statuses(mission)) >= 2, 30.0)
        dead = mission.probe.servers('/auv/plan_surfacing')
        mission.nodes['planner_node'].kill()
        killed_at, killed_depth = mission.last_state()[0], mission.last_state()[6]
        plans_before = len(mission.paths)
        restarted = mission.start_node('planner_node')
        # meanwhile the PID keeps tracking the last plan it has
        assert (
            mission.probe.spin_until(lambda: mission.last_state()[0] > killed_at + 3.0, 30.0)
            and mission.last_state()[6] < killed_depth - 1.0
        )
        # (the dead planner's service lingers in the graph: wait for the new one's)
        assert mission.probe.spin_until(
            lambda: mission.probe.servers('/auv/plan_surfacing') - dead, 60.0
        )
        since = len(mission.diagnostics)
        mission.probe.call(
            GetPlan,
            '/auv/plan_surfacing',
            GetPlan.Request(),
            timeout=60,
            wait_service=90,
            resend_every=5.0,
        )  # the mission asks the new planner, which plans from the live state and replans
        assert mission.probe.spin_until(lambda: replan_statuses(mission, since), 30.0)
        assert mission.wait_surfaced(sim_timeout=40.0)
        summary = mission.summary()
        assert restarted.running
    assert len(mission.paths) >= plans_before + 2 and np.all(np.diff(path_stamps(mission)) > 0)
    assert summary.values['surfaced']
    assert summary.values['pitch_at_surface_deg'] == pytest.approx(10.0, abs=2.0)


def test_a_request_storm_during_replanning_keeps_plans_in_order(tmp_path):
    import threading

    with Mission(
        'paper',
        50.0,
        rtf=2.0,
        log_dir=str(tmp_path),
        mode='feedforward_pid',
        pid_parameters=CAMPAIGN_TRACKERS['paper'],
        planner_parameters={'replan_period': 0.5, 'replan_freeze': 1.0},
    ) as mission:
        mission.plan()
        mission.go()
        answers, errors = [], []

        def storm():  # a second client in its own context, calling back to back
            try:
                with RosProbe(mission.domain, name='storm') as client:
                    for _ in range(6):
                        answers.append(
                            client.call(
                                GetPlan, '/auv/plan_surfacing', GetPlan.Request(), timeout=60
                            )
                        )
            except Exception as exc:  # noqa: BLE001 - reported below
                errors.append(exc)

        caller = threading.Thread(target=storm)
        caller.start()
        while caller.is_alive():
            mission.probe.spin_for(0.1)
        assert not errors, errors
        assert mission.wait_surfaced(sim_timeout=40.0)
        assert mission.nodes['planner_node'].running
    assert len(answers) == 6 and all(len(a.plan.poses) > 10 for a in answers)
    assert replan_statuses(mission)
    stamps = path_stamps(mission)
    # forward in time, each plan from a newer odometry than the last
    assert len(stamps) >= 8 and np.all(np.diff(stamps) > 0), stamps


@pytest.mark.parametrize(
    'estimator_parameters',
    [
        # the planner's Kalman filter, paper's default: the state, the disturbance and the
        # uncertain constants together, the switch led with its 0.5 s lookahead, which keeps
        # the solve's latency out of the switch (without it the node surfaced at 21.33 s,
        # before the optimum, off 10 deg)
        {'filter_odom_noise': [0.0] * 6},
        # the same filter, its constants asked for by name, and no lead
        {'filter_odom_noise': [0.0] * 6, 'estimate_constants': 'on', 'switch_lead': 0.0},
    ],
)
def test_replanning_on_the_estimated_disturbance_over_topics(tmp_path, estimator_parameters):
    # (the research constants estimator, replan_estimator, is flown offline in test_campaign
    # and test_guidance: the planner node runs the same Guidance object)
    from auv_bangbang.control.tracking import TrackerSettings
    from auv_bangbang.guidance.offline import fly_mission, MissionSetup
    from auv_bangbang.guidance.presets import guidance_settings

    guidance = 'closed_loop'

    # paper with 5 % more drag-induced pitch moment (c3 u|u|^0.86): offline, replanning on the
    # estimated disturbance surfaces near 10 deg within about 1 % of the vehicle's optimum
    constants = estimator_parameters.get('estimate_constants') == 'on'
    offline = fly_mission(
        MissionSetup(
            tracker=TrackerSettings(**CAMPAIGN_TRACKERS['paper']),
            truth_constants=('c3*1.05',),
            guidance=guidance_settings(
                guidance,
                replan_period=2.0,
                estimate_constants=constants or None,
                switch_lead=estimator_parameters.get('switch_lead'),
            ),
        )
    )
    with Mission(
        'paper',
        50.0,
        rtf=2.0,
        mode='feedforward_pid',
        log_dir=str(tmp_path),
        sim_parameters={'truth_constants': ['c3*1.05']},
        planner_parameters={'replan_period': 2.0, **estimator_parameters},
        pid_parameters=CAMPAIGN_TRACKERS['paper'],
        guidance=guidance,
    ) as mission:
        mission.plan()
        mission.go()
        assert mission.wait_surfaced(sim_timeout=60.0)
        summary = mission.summary()
    replans = replan_statuses(mission)
    # on time: every replan_period s of mission time, the planner seeing every odometry (up
    # to the first failure: a failed local solve falls back to a search of up to a period)
    stamps = [float(r['plan_stamp']) for r in replans]
    levels = [r['level'] for r in replans] + [DiagnosticStatus.WARN]
    stamps = stamps[: levels.index(DiagnosticStatus.WARN) + 1]
    assert len(stamps) >= 5 and np.diff(stamps) == pytest.approx(2.0, abs=0.11), stamps
    assert all(r['start_filtered'] == 'True' for r in replans)
    done = [r for r in replans if r['level'] == DiagnosticStatus.OK]

    def factors(replan):
        entries = replan['estimated_constants'].strip('[]').split(', ')
        return dict(e.split('*') for e in entries if e)

    # replans once the filter's estimate has formed
    estimates = [json.loads(r['disturbance']) for r in done]
    estimates = [d for d in estimates if any(d)]
    assert len(estimates) >= 3, [r['message'] for r in replans]
    # the planner saw the extra pitch acceleration, 0.05 c3 u|u|^0.86 at the cruise speed: each
    # odometry paired by stamp with the fin sim_node applied over it (auv/joint_states)
    table = make_model('paper').params['table']
    expected = 0.05 * table[2][2] * 6.9**1.86
    # shared with the constants (paper's default: estimated as states): every replan plans on
    # all 25 estimated, c3 larger, and on what is left of the disturbance, less than it
    for r in done[2:]:
        assert len(factors(r)) == 25 and float(factors(r)['c3']) > 1.0
    assert all(0.0 < d[2] < 0.95 * expected for d in estimates)
    # and the mission over topics flies as the offline loop does; within 2 % and 1 deg with
    # the lead, a threshold that the instants of the odometry move (23.10 s and 10.52 deg over
    # topics against 23.35 s and 10.00 deg, 2 of 10 runs beyond 1 %; without the lookahead,
    # 21.33 s)
    led = estimator_parameters.get('switch_lead') != 0.0
    v = summary.values
    assert v['surfaced'] and offline['surfaced']
    assert v['surfacing_time'] == pytest.approx(
        offline['surfacing_time'], rel=0.02 if led else 0.01
    )
    assert v['pitch_at_surface_deg'] == pytest.approx(
        offline['pitch_at_surface_deg'], abs=1.0 if led else 0.5
    )


def test_fossens_remus_flies_under_a_planner_on_prestero(tmp_path):
    # Fossen's REMUS 100 as the vehicle (sim_node truth_model): pitch-stable, its fastest climb
    # 197.546 s from 50 m (test_fossen), where the planner's Prestero model plans 71.6 s.
    # closed_loop with the default odometry noise learns the slower vehicle over topics, at 3x
    # (the demo's 2x: 201.3-208.8 s; 3x: 201.8 s; at 5x a replan's wall time is 2.5 times as
    # much mission time as at 2x: 203-210 s)
    out = tmp_path / 'fossen'
    argv = ['demo', '--model', 'remus100', '--truth-model', 'fossen_remus100', '--rtf', '3']
    assert cli_main(argv + ['--noise', 'default', '--out', str(out)]) == 0
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['simulated_vehicle']['truth_model'] == 'fossen_remus100'
    assert summary['first_planned_t_f'] < 72.0  # the planner's model is Prestero's
    # since a lone arc keeps its whole fin and ends on a pulse (replanning.LEVEL_SLACK) it
    # arrived at 198.52 and 202.08 s at 3x (8.58, 9.80 deg) and 199.43 s at 2x (9.05 deg),
    # 1.005-1.023 t*; before, 201.3-208.8 s
    assert summary['surfaced'] and summary['surfacing_time'] <= 1.05 * 197.546
    assert summary['pitch_at_surface_deg'] == pytest.approx(10.0, abs=2.0)
    action = summary['action']
    assert action['status'] == 'succeeded' and action['replans'] > 50
    assert action['final_planned_time'] > 190.0  # the plan in force learned the long climb
    # the summary measures the mission against the vehicle's own optimum, and the learned
    # model's optimum against it: a Prestero-shaped model that predicts the next seconds of
    # this vehicle need not climb as it does from the start (166 s offline)
    assert summary['vehicle_t_f'] == pytest.approx(197.546, abs=2e-3)
    assert summary['surfacing_time_ratio'] <= 1.05
    assert summary['learned_t_f'] is not None and -0.5 < summary['learned_error'] < 0.5
