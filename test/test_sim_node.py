"""sim_node over real topics: the node runs as a separate process on the test's own domain."""

import math
import re

from auv_bangbang.vehicle.models import make_model
from auv_bangbang.vehicle.surfacing import simulate_schedule
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import numpy as np
import pytest
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray
from std_srvs.srv import Trigger


FIN7 = math.radians(7.0)
STARTUP = 30.0  # s: process start, numba compile, discovery


def t_of(stamp):
    return stamp.sec + stamp.nanosec * 1e-9


def assert_flies_as_offline(states, truth, fin, until=3.0):
    """Check auv/state against ``truth`` flown offline with ``fin``; return the states by time."""
    from auv_bangbang.vehicle.truth import TruthSimulator

    offline_sim = TruthSimulator(truth)
    offline_sim.set_fin(fin)
    by_time = {}
    for k in range(1, int(round(until / 0.05)) + 1):
        offline_sim.advance(0.05 * k)
        by_time[round(offline_sim.t, 6)] = offline_sim.state.copy()
    true = {round(m.data[0], 6): np.array(m.data[1:7]) for m in states}
    checked = [t for t in true if 0 < t <= until]
    assert len(checked) > 50
    for t in checked:
        np.testing.assert_allclose(true[t], by_time[t], rtol=0, atol=1e-9)
    return true


def sim_status(messages, name='sim_node'):
    return [s for m in messages for s in m.status if name in s.name]


def offline(start, fin, duration):
    return simulate_schedule(make_model('paper'), [duration], [fin], start=start).final_state


def test_odometry_rate_frames_and_start_state(launch, probe):
    launch('sim_node', odom_rate=20.0, real_time_factor=4.0)
    # a deep queue: a probe that falls behind for a moment must not lose a message here
    odom = probe.subscribe('/auv/odom', Odometry, qos=200)
    assert probe.spin_until(lambda: len(odom) > 0, STARTUP)
    first = len(odom)
    probe.spin_for(3.0)
    arrivals = probe.arrivals['/auv/odom'][first:]
    wall_rate = (len(arrivals) - 1) / (arrivals[-1] - arrivals[0])
    assert wall_rate == pytest.approx(20.0 * 4.0, rel=0.2), f'{len(arrivals)} messages'
    steps = np.diff([t_of(m.header.stamp) for m in odom])
    assert np.allclose(steps, 0.05, atol=1e-6), f'stamp steps {sorted(set(steps.round(6)))}'
    msg = odom[0]
    assert msg.header.frame_id == 'odom_ned' and msg.child_frame_id == 'base_link_frd'
    # the vehicle started at the configured state with a neutral fin: compare with the model
    #
    # offline
    expected = offline([6.901, 0, 0, 0, 0, 50.0], 0.0, t_of(msg.header.stamp))
    pose, twist = msg.pose.pose, msg.twist.twist
    theta = 2 * math.atan2(pose.orientation.y, pose.orientation.w)
    got = [
        twist.linear.x,
        twist.linear.z,
        twist.angular.y,
        theta,
        pose.position.x,
        pose.position.z,
    ]
    assert np.allclose(got, expected, atol=1e-5)
    assert pose.position.y == 0 and pose.orientation.x == 0 and pose.orientation.z == 0


def test_constant_fin_matches_the_offline_model(launch, probe):
    launch('sim_node', real_time_factor=5.0)
    states = probe.subscribe('/auv/state', Float64MultiArray)
    assert probe.spin_until(lambda: len(states) > 0, STARTUP)
    assert states[0].layout.dim[0].label == 't,u,w,q,theta,x,z,fin,fin_cmd'

    def applied():
        return [m for m in states if m.data[7] == pytest.approx(-FIN7)]

    for _ in range(100):
        probe.publish('/auv/fin_cmd', Float64(data=-FIN7))
        if probe.spin_until(lambda: len(applied()) > 0, 0.1):
            break
    assert probe.spin_until(lambda: applied()[-1].data[0] - applied()[0].data[0] > 6.0, 10.0)
    run = applied()
    t0, x0 = run[0].data[0], np.array(run[0].data[1:7])
    for msg in (run[len(run) // 2], run[-1]):
        expected = offline(x0, -FIN7, msg.data[0] - t0)
        assert msg.data[6] == pytest.approx(expected[5], abs=1e-3)  # depth, m
        assert msg.data[4] == pytest.approx(expected[3], abs=1e-5)  # pitch, rad


def test_paper_schedule_surfaces(launch, probe):
    # real-time factor 2: the switch goes out on a state message's stamp, and 0.2 s of wall-clock
    # latency at a factor of 5 was a second of mission time late (11.3 deg at the surface)
    launch('sim_node', odom_rate=50.0, real_time_factor=2.0)
    states = probe.subscribe('/auv/state', Float64MultiArray)
    diagnostics = probe.subscribe('/diagnostics', DiagnosticArray)
    assert probe.spin_until(lambda: len(states) > 0, STARTUP)
    assert probe.call(Trigger, '/auv/sim/reset', Trigger.Request()).success
    mark = len(states)
    probe.publish('/auv/fin_cmd', Float64(data=-FIN7))
    assert probe.spin_until(lambda: any(m.data[7] < 0 for m in states[mark:]), 5.0)
    started = (
        next(m for m in states[mark:] if m.data[7] < 0).data[0] - 0.02
    )  # the -7 deg tick began here
    switched = False

    def surfaced():
        nonlocal switched
        if not switched and states[-1].data[0] >= started + 13.8698 - 0.01:
            probe.publish('/auv/fin_cmd', Float64(data=FIN7))
            switched = True
        return any(s.values and s.message.startswith('surfaced') for s in sim_status(diagnostics))

    assert probe.spin_until(surfaced, 30.0)
    status = next(s for s in sim_status(diagnostics) if s.message.startswith('surfaced'))
    values = {kv.key: kv.value for kv in status.values}
    assert float(values['depth']) == 0.0
    assert float(values['pitch_deg']) == pytest.approx(10.0, abs=1.0)
    assert float(values['event_time']) - started == pytest.approx(21.87, abs=0.3)
    # the state is held at the surface afterwards
    probe.spin_for(0.5)
    assert states[-1].data[6] == 0.0


def test_bad_commands_saturation_and_reset(launch, probe):
    sim = launch('sim_node', real_time_factor=4.0)
    states = probe.subscribe('/auv/state', Float64MultiArray)
    assert probe.spin_until(lambda: len(states) > 0, STARTUP)
    probe.publish('/auv/fin_cmd', Float64(data=1.0))  # 57 deg: saturates at 7 deg
    assert probe.spin_until(lambda: states[-1].data[7] == pytest.approx(FIN7), 5.0)
    mark = len(states)
    for bad in (math.nan, math.inf, -math.inf):
        probe.publish('/auv/fin_cmd', Float64(data=bad))
    probe.spin_for(1.0)
    assert len(states) > mark + 10 and all(m.data[7] == pytest.approx(FIN7) for m in states[mark:])
    assert sim.running
    with pytest.raises(ValueError, match='resend_every'):
        probe.call(Trigger, '/auv/sim/reset', Trigger.Request(), resend_every=0.0)
    # (a request safe to repeat may be resent until it is answered: here the first one is)
    mark = len(states)
    response = probe.call(Trigger, '/auv/sim/reset', Trigger.Request(), resend_every=2.0)
    assert response.success and 'reset' in response.message
    reset_time = float(re.search(r'at t = ([0-9.]+) s', response.message).group(1))

    def first_step_after_reset():  # (it may arrive before the service's answer)
        return next((m.data for m in states[mark:] if m.data[0] > reset_time + 1e-9), None)

    assert probe.spin_until(first_step_after_reset, 5.0)
    after = first_step_after_reset()
    assert after[0] == pytest.approx(reset_time + 0.05)  # one 20 Hz step after the reset
    assert after[7] == 0.0  # fin back to neutral
    assert after[6] == pytest.approx(50.0, abs=0.01) and 0 < after[5] < 6.901 * 0.06
    assert 'non-finite fin command' in sim.log()


def test_joint_states_report_the_fin_applied_over_each_step(launch, probe):
    # lockstep: a step per command, so each command is the fin of exactly one step
    launch('sim_node', real_time_factor=5.0, lockstep=True, lockstep_timeout=5.0)
    odom = probe.subscribe('/auv/odom', Odometry)
    joints = probe.subscribe('/auv/joint_states', JointState)
    assert probe.spin_until(lambda: odom and joints, STARTUP)

    def ns(msg):
        return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec

    commands = [math.radians(-3.0), math.radians(5.0), 1.0, -1.0, 0.0]  # 1 rad saturates
    sent = {}
    for fin in commands:
        count = len(odom)
        sent[ns(odom[-1])] = fin  # held from this odometry's instant to the next
        probe.publish('/auv/fin_cmd', Float64(data=fin))
        assert probe.spin_until(lambda: len(odom) > count, 10.0)
    assert probe.spin_until(lambda: ns(joints[-1]) >= ns(odom[-1]), 5.0)
    by_stamp = {ns(m): m for m in joints}
    assert {ns(m) for m in odom} <= set(by_stamp)  # one with every odometry
    for stamp, fin in sent.items():
        applied = by_stamp[stamp + 50_000_000]  # stamped at the end of the 20 Hz step
        assert list(applied.name) == ['stern_plane']
        assert applied.position[0] == pytest.approx(float(np.clip(fin, -FIN7, FIN7)))


def test_the_fin_servo_lags_the_command_and_joint_states_report_it(launch, probe):
    # a 0.1 s servo in lockstep: after a step command the fin answers 1 - exp(-t / 0.1), the
    # state says what was commanded, joint_states the actual fin and its rate
    launch(
        'sim_node',
        real_time_factor=5.0,
        lockstep=True,
        lockstep_timeout=5.0,
        fin_time_constant=0.1,
    )
    states = probe.subscribe('/auv/state', Float64MultiArray)
    joints = probe.subscribe('/auv/joint_states', JointState)
    assert probe.spin_until(lambda: states and joints, STARTUP)
    t0 = states[-1].data[0]
    for _ in range(8):  # one command a step, each answered by the next step
        count = len(states)
        probe.publish('/auv/fin_cmd', Float64(data=-FIN7))
        assert probe.spin_until(lambda: len(states) > count, 10.0)
    probe.spin_for(0.3)
    after = [m.data for m in states if m.data[0] > t0 + 1e-9]
    assert len(after) >= 6 and all(d[8] == pytest.approx(-FIN7) for d in after)
    for d in after:
        expected = -FIN7 * (1.0 - math.exp(-(d[0] - t0) / 0.1))
        assert d[7] == pytest.approx(expected, abs=1e-12)
    last = joints[-1]
    fin, rate = last.position[0], last.velocity[0]
    assert rate == pytest.approx((-FIN7 - fin) / 0.1, rel=1e-9) and rate < 0


def test_literal_table_diverges_and_the_node_keeps_serving(launch, probe):
    sim = launch('sim_node', model='paper_literal', real_time_factor=4.0)
    diagnostics = probe.subscribe('/diagnostics', DiagnosticArray)
    odom = probe.subscribe('/auv/odom', Odometry)

    def diverged_count():
        return sum(
            1 for s in sim_status(diagnostics) if s.level == s.ERROR and 'diverged' in s.message
        )

    assert probe.spin_until(lambda: diverged_count() > 0, STARTUP)
    assert sim.running
    assert probe.call(Trigger, '/auv/sim/reset', Trigger.Request()).success
    before = diverged_count()
    assert probe.spin_until(lambda: diverged_count() > before, 10.0)  # and it diverges again
    probe.spin_for(0.5)
    last = odom[-1]
    assert math.isfinite(last.pose.pose.position.z) and math.isfinite(last.twist.twist.linear.x)
    assert sim.running and 'diverged' in sim.log()


def test_invalid_parameters_are_rejected_with_a_reason(launch, probe):
    bad = launch('sim_node', fin_limit_deg=90.0)
    bad.process.wait(STARTUP)
    assert bad.returncode == 1 and 'fin_limit_deg' in bad.log() and 'out of range' in bad.log()
    bad_constant = launch('sim_node', model_constants=['thrust=abc'])
    bad_constant.process.wait(STARTUP)
    assert bad_constant.returncode == 1 and "is not 'name=value'" in bad_constant.log()
    for name, value, text in (
        ('truth_constants', ['M_uud*0.9'], 'unknown constant'),
        ('truth_model', 'paper_literal', 'truth_model'),
        ('odom_noise', [0.1] * 5, '6 standard deviations'),
        ('current', [0.0, 0.1, 0.0], '[north, down]'),
    ):
        refused = launch('sim_node', **{name: value})
        refused.process.wait(STARTUP)
        assert refused.returncode == 1 and text in refused.log(), refused.log()

    sim = launch('sim_node', real_time_factor=2.0)
    odom = probe.subscribe('/auv/odom', Odometry)
    assert probe.spin_until(lambda: len(odom) > 0, STARTUP)
    results = probe.set_parameters('sim_node', {'odom_rate': -5.0})
    assert not results[0].successful and 'odom_rate out of range' in results[0].reason
    results = probe.set_parameters('sim_node', {'model': 'remus100'})
    assert not results[0].successful and 'read-only' in results[0].reason
    results = probe.set_parameters('sim_node', {'real_time_factor': 8.0})
    assert results[0].successful
    assert sim.running


def test_a_vehicle_of_another_model_family(launch, probe):
    """truth_model: Fossen's REMUS 100 under the shared Prestero model, with its own constants."""
    from std_srvs.srv import SetBool

    launch(
        'sim_node',
        model='remus100',
        model_constants=['M_uud*0.9'],  # the planner's: not the vehicle's
        truth_model='fossen_remus100',
        truth_constants=['Cd*1.1'],
        real_time_factor=4.0,
        start_paused=True,
    )
    states = probe.subscribe('/auv/state', Float64MultiArray)
    joints = probe.subscribe('/auv/joint_states', JointState)
    assert probe.spin_until(lambda: len(states) > 0, STARTUP)
    assert states[-1].data[1] == pytest.approx(1.5449, abs=1e-4)  # Fossen's cruise at 923 rpm
    probe.publish('/auv/fin_cmd', Float64(data=-FIN7))
    probe.spin_for(0.3)
    assert probe.call(SetBool, '/auv/sim/pause', SetBool.Request(data=False)).success
    assert probe.spin_until(lambda: states[-1].data[0] > 3.0, 20.0)
    truth = make_model('fossen_remus100').with_constants(['Cd*1.1'])
    assert_flies_as_offline(states, truth, -FIN7)
    # its servo (0.1 s) lags the command: a tenth of a second in, the fin is 63 % of the way
    early = [m for m in joints if 0.09 < t_of(m.header.stamp) < 0.11]
    assert early and -FIN7 * 0.7 < early[0].position[0] < -FIN7 * 0.55


def test_truth_model_current_noise_and_latency(launch, probe):
    """The simulated vehicle is the truth (auv/state); odometry is its measurement."""
    from auv_bangbang.ros.convert import odometry_state
    from auv_bangbang.vehicle.truth import DEFAULT_NOISE, SensorModel
    from std_srvs.srv import SetBool

    latency, seed = 0.2, 11
    launch(
        'sim_node',
        real_time_factor=4.0,
        start_paused=True,
        truth_constants=['thrust*0.95', 'c7=-0.01'],
        current=[0.02, 0.05],
        odom_noise=list(DEFAULT_NOISE),
        noise_seed=seed,
        odom_latency=latency,
    )
    states = probe.subscribe('/auv/state', Float64MultiArray)
    odom = probe.subscribe('/auv/odom', Odometry)
    assert probe.spin_until(lambda: len(states) > 0, STARTUP)
    probe.publish('/auv/fin_cmd', Float64(data=-FIN7))
    probe.spin_for(0.3)
    assert probe.call(SetBool, '/auv/sim/pause', SetBool.Request(data=False)).success
    assert probe.spin_until(lambda: states[-1].data[0] > 3.0, 20.0)
    # the truth: the shared model with the truth constants, in the current, same integrator
    truth = (
        make_model('paper').with_constants(['thrust*0.95', 'c7=-0.01']).with_current(0.02, 0.05)
    )
    true = assert_flies_as_offline(states, truth, -FIN7)
    # odometry: the true state `latency` earlier, stamped at that instant, plus the seeded noise
    sensor = SensorModel(noise=DEFAULT_NOISE, latency=latency, seed=seed)
    compared = 0
    for msg in odom:
        stamp = round(t_of(msg.header.stamp), 6)
        if stamp not in true or stamp <= 0:
            continue
        np.testing.assert_allclose(
            odometry_state(msg), true[stamp] + sensor.noise_at(t_of(msg.header.stamp)), atol=1e-9
        )
        compared += 1
    assert compared > 40
    newest_state, newest_odom = states[-1].data[0], max(t_of(m.header.stamp) for m in odom)
    assert newest_state - newest_odom == pytest.approx(latency, abs=0.051)
    noise = np.array(
        [m.pose.pose.position.z for m in odom if round(t_of(m.header.stamp), 6) in true]
    ) - np.array(
        [
            true[round(t_of(m.header.stamp), 6)][5]
            for m in odom
            if round(t_of(m.header.stamp), 6) in true
        ]
    )
    assert 0.02 < np.std(noise) < 0.1  # 0.05 m depth noise
