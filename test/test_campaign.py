"""The offline mission loop and Monte-Carlo campaigns (process pool, Dask, command line)."""

from dataclasses import replace
import json
import math

from auv_bangbang.control.pid import MODES
from auv_bangbang.control.tracking import TrackerSettings
from auv_bangbang.guidance.offline import (
    fly_mission,
    MissionSetup,
    planner_request,
    truth_model,
    vehicle_optimum,
)
from auv_bangbang.guidance.planning import solve_surfacing
from auv_bangbang.guidance.presets import guidance_settings, GuidanceSettings
from auv_bangbang.tools.campaign import (
    CampaignConfig,
    draw_runs,
    prepare_setups,
    run_campaign,
    summarize,
)
from auv_bangbang.tools.cli import main as cli_main
from auv_bangbang.vehicle.models import make_model
from auv_bangbang.vehicle.truth import DEFAULT_NOISE, SensorModel
import numpy as np
import pytest


#: feedforward_pid gains tuned with the plan's pitch rate on the paper model's nominal plan
#: (bench/bench_tuning.py, seed 0; the demo's tuning keeps the schedule alone there, zero gains,
#: whose nominal ISE is lower, but these tests need feedback)
PAPER_TRACKER = TrackerSettings(
    mode='feedforward_pid', kp=-402.8, ki=-0.4, kd=-52.7, reference_rate=True
)
OPEN_LOOP = guidance_settings('open_loop')


def replanning(name: str, period: float = 2.0, freeze: float = 3.0) -> GuidanceSettings:
    """Guidance ``name`` replanning every ``period`` s, none in the last ``freeze`` s."""
    return guidance_settings(name, replan_period=period, replan_freeze=freeze)


def test_nominal_offline_mission_surfaces_as_planned():
    flown = fly_mission(MissionSetup(tracker=PAPER_TRACKER, guidance=OPEN_LOOP), record=True)
    assert flown['planned'] and flown['planned_t_f'] == pytest.approx(21.8674, abs=1e-3)
    assert flown['surfaced'] and flown['surfacing_time'] == pytest.approx(
        flown['planned_t_f'], abs=0.01
    )
    assert flown['pitch_at_surface_deg'] == pytest.approx(10.0, abs=0.05)
    assert flown['max_depth_excursion'] < 0.05
    np.testing.assert_array_equal(flown['states'], flown['measured'])  # no noise, no latency


def test_the_schedule_flown_alone_arrives_at_the_planned_pitch_and_time():
    # REMUS on its fin schedule alone, 20 Hz commands: fed forward as the schedule's mean over
    # each hold, the switch keeps its instant; sampled at each command it comes up to 0.05 s
    # late, and the unstable vehicle arrives 0.3 deg steep (an ideal fin: the servo's lag
    # would move the switch too)
    setup = MissionSetup(
        model='remus100',
        tracker=TrackerSettings(mode='feedforward'),
        max_pitch_deg=0.0,
        guidance=OPEN_LOOP,
        fin_time_constant=0.0,
    )
    averaged = fly_mission(setup)
    assert averaged['surfaced'] and averaged['surfacing_time'] == pytest.approx(
        averaged['planned_t_f'], abs=0.01
    )
    assert averaged['pitch_at_surface_deg'] == pytest.approx(10.0, abs=0.05)
    sampled = fly_mission(
        replace(setup, tracker=TrackerSettings(mode='feedforward', average_feedforward=False))
    )
    assert sampled['surfaced'] and sampled['pitch_at_surface_deg'] > 10.2


def test_open_loop_fails_on_a_vehicle_that_is_not_the_model():
    # REMUS with 10 % less fin moment: the plan-once scheme never reaches the surface
    tracker = TrackerSettings(
        mode='feedforward_pid', kp=-410.6, ki=-136.9, kd=0.0, reference_rate=False
    )
    weak = fly_mission(
        MissionSetup(
            model='remus100',
            tracker=tracker,
            truth_constants=('M_uud*0.9',),
            max_pitch_deg=0.0,
            guidance=OPEN_LOOP,
        )
    )
    assert weak['planned_t_f'] == pytest.approx(63.595, abs=0.01)  # the planner does not know
    assert (
        not weak['surfaced'] and weak['status'] == 'timeout' and weak['max_depth_excursion'] > 1.0
    )
    # the paper model with 10 % less pitch moment from drag (c3): late
    late = fly_mission(
        MissionSetup(tracker=PAPER_TRACKER, truth_constants=('c3*0.9',), guidance=OPEN_LOOP)
    )
    assert late['surfaced'] and late['surfacing_time'] > 1.2 * late['planned_t_f']


def test_draws_come_from_the_seed_alone():
    names = make_model('remus100').uncertain_constants()
    config = CampaignConfig(model='remus100', runs=20, seed=7, uncertainty=0.1, current=0.05)
    first, again = (
        draw_runs(config, names),
        draw_runs(replace(config, guidance=('open_loop',)), names),
    )
    assert first == again
    assert draw_runs(replace(config, seed=8), names) != first
    factors = np.array([list(d.factors.values()) for d in first])
    assert factors.shape == (20, len(names)) and np.all((factors >= 0.9) & (factors <= 1.1))
    assert (
        all(abs(d.current_down) <= 0.05 for d in first)
        and len({d.noise_seed for d in first}) == 20
    )
    # a draw replays as sim_node truth_constants: exactly the same vehicle
    replayed = make_model('remus100').with_constants(first[3].truth_constants)
    for name, factor in first[3].factors.items():
        assert replayed.constants()[name] == make_model('remus100').constants()[name] * factor


def test_summary_statistics():
    rows = [
        {
            'guidance': 'g',
            'success': s,
            'surfaced': f,
            't_f_star': t,
            'pitch_error_deg': p,
            'time_ratio': r,
        }
        for s, f, t, p, r in [
            (True, True, 20.0, 1.0, 1.01),
            (False, True, 21.0, -3.0, 1.02),
            (False, False, 22.0, None, None),
            (False, True, None, 0.5, None),
        ]
    ]
    summary = summarize(rows, ['g'])
    assert (
        summary['runs'] == 4
        and summary['success_rate'] == 0.25
        and summary['surfaced_rate'] == 0.75
    )
    assert summary['truth_feasible_rate'] == 0.75 and summary[
        'success_rate_feasible'
    ] == pytest.approx(1 / 3)
    assert summary['pitch_error_deg']['median'] == 1.0 and summary['pitch_error_deg']['max'] == 3.0
    assert summary['time_ratio']['n'] == 2 and summary['time_ratio']['max'] == 1.02


@pytest.fixture(scope='module')
def campaign_inputs():
    config = CampaignConfig(
        model='paper',
        runs=3,
        seed=5,
        uncertainty=0.1,
        current=0.05,
        noise='default',
        guidance=('open_loop',),
    )
    return config, {'open_loop': MissionSetup(tracker=PAPER_TRACKER, guidance=OPEN_LOOP)}


def _numbers(result):
    return [
        (r['run'], r['success'], r['surfacing_time'], r['pitch_error_deg'], r['t_f_star'])
        for r in result['rows']
    ]


def test_pool_and_dask_cluster_give_the_same_campaign(campaign_inputs):
    from dask.distributed import LocalCluster

    config, setups = campaign_inputs
    serial = run_campaign(config, workers=1, setups=setups)
    pooled = run_campaign(config, workers=2, setups=setups)
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        distributed = run_campaign(config, scheduler=cluster.scheduler_address, setups=setups)
    assert _numbers(serial) == _numbers(pooled) == _numbers(distributed)
    assert [r['run'] for r in serial['rows']] == [0, 1, 2]
    for row in serial['rows']:
        assert row['t_f_star'] is None or 15.0 < row['t_f_star'] < 35.0
        assert row['success'] == (
            row['surfaced']
            and row['t_f_star'] is not None
            and abs(row['pitch_error_deg']) <= 2.0
            and row['time_ratio'] <= 1.05
        )


def test_montecarlo_command_json_and_outputs(tmp_path, capsys):
    out = tmp_path / 'mc'
    assert (
        cli_main(
            [
                'montecarlo',
                '--runs',
                '2',
                '--workers',
                '1',
                '--seed',
                '1',
                '--json',
                '--quiet',
                '--out',
                str(out),
            ]
        )
        == 0
    )
    result = json.loads(capsys.readouterr().out)
    for key in ('runs', 'success_rate', 'surfaced_rate', 'pitch_error_deg', 'time_ratio', 'rows'):
        assert key in result
    assert result['runs'] == 2 and set(result['pitch_error_deg']) >= {'median', 'p95', 'max'}
    assert result['config']['max_pitch_deg'] == 0.0  # paper's default: no bound, recorded
    # the default: both presets on the same draws, each with its own controller: closed_loop
    # the schedule plus the low-gain loop and a replan every second, open_loop a PID tuned once
    # on the nominal plan
    assert result['config']['guidance'] == ['open_loop', 'closed_loop']
    assert set(result['by_guidance']) == {'open_loop', 'closed_loop'}
    closed = result['controllers']['closed_loop']
    assert closed['mode'] == 'feedforward_pid' and closed['ise'] is None
    assert closed['gains'] == {'kp': -3.0, 'ki': 0.0, 'kd': 0.0}
    assert result['controllers']['open_loop']['ise'] is not None
    settings = result['config']['guidance_settings']
    assert (
        settings['closed_loop']['replan_period'],
        settings['closed_loop']['replan_freeze'],
    ) == (
        1.0,
        1.0,
    )
    assert settings['closed_loop']['estimator'] == 'kalman'
    assert settings['open_loop']['replan_period'] == 0.0
    assert [r['guidance'] for r in result['rows']] == ['open_loop', 'closed_loop'] * 2
    assert all(r['replans'] == 0 for r in result['rows'] if r['guidance'] == 'open_loop')
    assert all(r['replans'] > 10 for r in result['rows'] if r['guidance'] == 'closed_loop')
    row = result['rows'][0]
    for key in (
        'truth_constants',
        'current_down',
        'noise_seed',
        'surfaced',
        'surfacing_time',
        'pitch_at_surface_deg',
        'max_depth_excursion',
        't_f_star',
        'factors',
    ):
        assert key in row
    assert len(row['truth_constants']) == len(make_model('paper').uncertain_constants())
    lines = (out / 'runs.csv').read_text().splitlines()
    assert len(lines) == 5 and lines[0].startswith('run,guidance,success')
    for name in ('pitch_vs_time.png', 'success_by_coefficient.png'):
        assert (out / name).stat().st_size > 10_000


@pytest.mark.parametrize(
    'args, text',
    [
        (['--runs', '0'], 'runs'),
        (['--uncertainty', '2'], 'uncertainty'),
        (['--current', '-0.1'], 'current'),
        (['--workers', '0'], 'workers'),
    ],
)
def test_montecarlo_bad_input_exits_2_with_a_reason(args, text, capsys):
    assert cli_main(['montecarlo', '--quiet', *args]) == 2
    assert text in capsys.readouterr().err


def test_montecarlo_unknown_model_exits_2(capsys):
    with pytest.raises(SystemExit) as exit_info:
        cli_main(['montecarlo', '--model', 'submarine'])
    assert exit_info.value.code == 2 and 'submarine' in capsys.readouterr().err


def test_replanning_guidance_surfaces_a_vehicle_open_loop_loses():
    # REMUS with 10 % less fin moment: plan once and it never surfaces; replanning every 2 s
    # from the measured state on the nominal model (the last arc 1 deg inside the fin limit)
    # brings it up at 10.3 deg, on the changed vehicle's own optimum time (65.59 s); an ideal
    # fin, as the high-gain PID was tuned for (test_a_servo_... flies the servo)
    tracker = TrackerSettings(
        mode='feedforward_pid', kp=-410.6, ki=-136.9, kd=0.0, reference_rate=False
    )
    setup = MissionSetup(
        model='remus100',
        tracker=tracker,
        truth_constants=('M_uud*0.9',),
        max_pitch_deg=0.0,
        guidance=replanning('replan'),
        fin_time_constant=0.0,
    )
    replanned = fly_mission(setup)
    assert replanned['surfaced'] and replanned['replans'] > 20
    assert replanned['pitch_at_surface_deg'] == pytest.approx(10.0, abs=0.5)
    assert replanned['surfacing_time'] == pytest.approx(65.59, rel=0.005)
    assert replanned['surfacing_time'] == pytest.approx(replanned['final_planned_t_f'], rel=0.005)


def test_a_servo_breaks_a_high_gain_pid_that_the_closed_loop_spares():
    # the nominal REMUS within its 30-deg bound, its stern plane a 0.1 s lag (the default):
    # the PID the demo tunes on the ideal loop chatters into the servo and never surfaces;
    # closed_loop's low-gain loop, replanning every second, arrives on time and level
    tuned = TrackerSettings(
        mode='feedforward_pid', kp=-122.48, ki=-280.52, kd=-21.01, reference_rate=True
    )
    ideal = fly_mission(
        MissionSetup(model='remus100', tracker=tuned, guidance=OPEN_LOOP, fin_time_constant=0.0)
    )
    chattering = fly_mission(MissionSetup(model='remus100', tracker=tuned, guidance=OPEN_LOOP))
    closed = fly_mission(MissionSetup.preset('closed_loop', model='remus100'))
    assert ideal['surfaced'] and ideal['fin_travel_deg'] > 1000  # a relay at 20 Hz
    assert not chattering['surfaced'] and chattering['status'] == 'timeout'
    assert closed['surfaced'] and closed['pitch_at_surface_deg'] == pytest.approx(10.0, abs=0.5)
    assert closed['surfacing_time'] == pytest.approx(closed['planned_t_f'], rel=0.005)
    assert closed['fin_travel_deg'] < 60.0


def test_replanning_on_the_nominal_paper_vehicle_flies_the_open_loop_mission():
    nominal = MissionSetup(tracker=PAPER_TRACKER, guidance=OPEN_LOOP)
    open_loop = fly_mission(nominal)
    replanned = fly_mission(replace(nominal, guidance=replanning('replan')))
    assert replanned['replans'] > 5 and replanned['replan_failures'] == 0
    assert replanned['surfacing_time'] == pytest.approx(open_loop['surfacing_time'], rel=0.005)
    assert replanned['pitch_at_surface_deg'] == pytest.approx(
        open_loop['pitch_at_surface_deg'], abs=0.1
    )


def test_replanning_on_what_the_kalman_filter_learns_reaches_the_truth_optimum():
    # 5 % more drag-induced pitch moment (c3): flown on the nominal model, open loop or
    # replanned, the vehicle cannot pitch down in time (17 deg at the surface); replanned on
    # the model plus what the Kalman filter learns, it arrives near 10 deg at its optimum
    setup = MissionSetup(tracker=PAPER_TRACKER, truth_constants=('c3*1.05',))
    t_f_star = solve_surfacing(planner_request(setup, truth_model(setup).start, truth=True))
    assert t_f_star['t_f'] == pytest.approx(22.243, abs=0.01)
    replanned = fly_mission(replace(setup, guidance=replanning('replan')))
    unled = replace(replanning('closed_loop'), switch_lead=0.0)
    learned = fly_mission(replace(setup, guidance=unled))
    assert replanned['pitch_at_surface_deg'] > 15.0
    assert learned['surfaced'] and learned['pitch_at_surface_deg'] == pytest.approx(10.0, abs=1.5)
    assert learned['surfacing_time'] == pytest.approx(t_f_star['t_f'], rel=0.02)
    # paper's default leads the switch (half a standard deviation of the switch time, which
    # the odometry's noise needs; its lookahead with it): it pays for it here, without noise:
    # it switches early, and arrives at 10 deg within a campaign's 5 % (22.454 s without it,
    # 23.350 s with it)
    led = fly_mission(replace(setup, guidance=replanning('closed_loop')))
    assert led['surfaced'] and led['pitch_at_surface_deg'] == pytest.approx(10.0, abs=1.0)
    assert learned['surfacing_time'] < led['surfacing_time'] <= 1.05 * t_f_star['t_f']


def test_replanning_on_the_estimated_constants_reaches_the_truth_optimum():
    # the same vehicle (c3 5 % up), replanned on the model with its uncertain constants
    # estimated from the odometry and the fins: c3 is found, and it arrives at 10 deg within
    # 3 % of its optimum (22.71 s: 2.1 %; a campaign counts 5 % a success)
    from auv_bangbang.guidance.observers import ConstantsEstimator
    from auv_bangbang.guidance.offline import _nominal
    from auv_bangbang.vehicle.truth import TruthSimulator

    setup = MissionSetup(
        tracker=PAPER_TRACKER,
        truth_constants=('c3*1.05',),
        guidance=replanning('replan_estimator'),
    )
    estimated = fly_mission(setup)
    assert estimated['surfaced'] and estimated['replans'] > 5
    assert estimated['pitch_at_surface_deg'] == pytest.approx(10.0, abs=1.0)
    assert estimated['surfacing_time'] == pytest.approx(22.243, rel=0.03)
    # what it estimates after 8 s of the nose-up arc, odometry at 20 Hz
    sim = TruthSimulator(truth_model(setup), 0.005, setup.sensor)
    estimator = ConstantsEstimator(_nominal(setup))
    sim.set_fin(-math.radians(setup.fin_limit_deg))
    for k in range(161):
        y = sim.measure()
        estimator.add(y.stamp, y.state, sim.fin)
        sim.advance((k + 1) / 20.0)
    found = estimator.estimate()
    assert found['c3'] == pytest.approx(1.05, abs=0.02)
    others = [abs(f - 1.0) for n, f in found.items() if n != 'c3']
    assert max(others) < 0.03


def test_missions_and_campaigns_plan_within_the_models_default_pitch_bound():
    start = (0.0,) * 5 + (50.0,)
    assert planner_request(MissionSetup(model='remus100'), start).max_pitch_deg == 30.0
    assert planner_request(MissionSetup(), start).max_pitch_deg is None  # paper: none
    unbounded = MissionSetup(model='remus100', max_pitch_deg=0.0)
    assert planner_request(unbounded, start, truth=True).max_pitch_deg is None
    with pytest.raises(ValueError, match='max_pitch_deg'):
        MissionSetup(model='remus100', max_pitch_deg=-1.0)
    assert CampaignConfig(model='remus100').max_pitch_deg is None  # resolved per mission


def test_the_command_offers_every_guidance_the_loop_flies():
    from auv_bangbang.guidance.presets import GUIDANCE
    from auv_bangbang.tools.cli import build_parser

    parser = build_parser()
    for guidance in GUIDANCE:
        args = parser.parse_args(['montecarlo', '--guidance', 'open_loop', guidance])
        assert args.guidance == ['open_loop', guidance]


def test_a_campaign_flies_each_guidance_with_its_controller_or_given_gains(capsys):
    config = CampaignConfig(model='paper', runs=1)
    # each preset its own: closed_loop the low-gain loop, open_loop tuned on the nominal plan
    setups, reports = prepare_setups(config)
    closed = setups['closed_loop'].tracker
    assert (closed.mode, closed.kp, closed.ki, closed.kd) == ('feedforward_pid', -3.0, 0.0, 0.0)
    assert setups['closed_loop'].guidance == guidance_settings('closed_loop')
    assert setups['open_loop'].guidance.replan_period == 0.0
    assert reports['open_loop']['ise'] is not None and reports['open_loop']['ise'] < 1e-6
    assert setups['open_loop'].tracker.mode in MODES and reports['closed_loop']['ise'] is None
    # given gains, for every guidance
    given, reports = prepare_setups(
        replace(config, tracker=('feedforward_pid', -5.0, 0.0, 0.0, True))
    )
    assert all(s.tracker.kp == -5.0 for s in given.values())
    assert all(r['gains'] == {'kp': -5.0, 'ki': 0.0, 'kd': 0.0} for r in reports.values())
    with pytest.raises(ValueError, match='tracker'):
        CampaignConfig(tracker=('pid', math.nan, 0.0, 0.0, True))
    assert cli_main(['montecarlo', '--gains', '-3,0', '--runs', '1']) == 2
    assert '--gains takes KP,KI,KD' in capsys.readouterr().err
    from auv_bangbang.tools.cli import build_parser
    from auv_bangbang.tools.cli.montecarlo import _campaign_tracker

    assert _campaign_tracker(build_parser().parse_args(['montecarlo', '--gains', 'tune'])) == (
        'tune'
    )
    assert _campaign_tracker(build_parser().parse_args(['montecarlo'])) is None
    # research options reach the replanning guidances only, and bad ones are refused
    options = replace(config, guidance_options={'replan_period': 2.0, 'replan_freeze': 0.5})
    quick, _ = prepare_setups(replace(options, tracker=('feedforward_pid', -3.0, 0, 0, True)))
    assert (
        quick['closed_loop'].guidance.replan_period,
        quick['closed_loop'].guidance.replan_freeze,
    ) == (
        2.0,
        0.5,
    )
    assert quick['open_loop'].guidance.replan_period == 0.0
    with pytest.raises(ValueError, match='replan_period'):
        replace(config, guidance_options={'replan_period': -1.0})
    with pytest.raises(ValueError, match='unknown guidance option'):
        replace(config, guidance_options={'period': 1.0})
    assert cli_main(['montecarlo', '--replan-period', '-1', '--runs', '1']) == 2
    assert 'replan_period must be in [0, 600] s' in capsys.readouterr().err
    # a pitch bound reaches the plans: the paper's plan held within 30 deg is 23.113 s
    bounded, reports = prepare_setups(
        replace(config, max_pitch_deg=30.0, tracker=('feedforward_pid', -3.0, 0, 0, True))
    )
    assert bounded['closed_loop'].max_pitch_deg == 30.0
    assert reports['closed_loop']['nominal_t_f'] == pytest.approx(23.113, abs=2e-3)
    assert cli_main(['montecarlo', '--max-pitch-deg', '95', '--runs', '1']) == 2
    assert '--max-pitch-deg must be in [0, 90)' in capsys.readouterr().err
    with pytest.raises(ValueError, match='max_pitch_deg'):
        CampaignConfig(max_pitch_deg=-1.0)


@pytest.mark.parametrize(
    'guidance',
    [guidance_settings('replan', state_filter=True), guidance_settings('closed_loop')],
    ids=['replan-state_filter', 'closed_loop'],
)
def test_replans_from_the_filtered_state_surface_a_noisy_vehicle_open_loop_loses(guidance):
    # REMUS with 10 % less fin moment and the default odometry noise, flown on the schedule
    # alone: plan once and it never surfaces; replanning every second from the Kalman-filtered
    # state (on the nominal model, or on what the filter estimates) brings it up
    # within 2 deg of 10 deg and 3 % of the changed vehicle's own optimum (65.59 s; the
    # 3-deg last-arc margin costs this vehicle, whose fin is weaker than the draws', up to
    # 1.6 %: a campaign counts 5 % a success)
    setup = MissionSetup(
        model='remus100',
        max_pitch_deg=0.0,  # the unbounded optimum above
        tracker=TrackerSettings(mode='feedforward'),
        truth_constants=('M_uud*0.9',),
        sensor=SensorModel(noise=DEFAULT_NOISE, seed=0),
        guidance=OPEN_LOOP,
    )
    assert not fly_mission(setup)['surfaced']
    flown = fly_mission(replace(setup, guidance=guidance))
    assert flown['surfaced'] and flown['replans'] > 40
    assert flown['pitch_at_surface_deg'] == pytest.approx(10.0, abs=2.0)
    assert 0.99 * 65.59 <= flown['surfacing_time'] <= 1.03 * 65.59
    with pytest.raises(ValueError, match='disturbance_walk'):
        GuidanceSettings(disturbance_walk=0.0)
    with pytest.raises(ValueError, match='current_walk'):
        GuidanceSettings(current_walk=-1.0)


def test_the_vehicles_optimum_aims_at_the_nearest_reachable_pitch_where_the_target_is_not():
    # the paper vehicle with a 3.75 deg fin cannot arrive at 10 deg, but can at 12: its own
    # optimum is at the reachable pitch nearest 10 (to 2^-5 of the 2 deg band), no nearer
    setup = MissionSetup.preset('closed_loop', model='paper', fin_limit_deg=3.75)
    start = truth_model(setup).start
    assert not vehicle_optimum(setup, start)['success']  # no band: the target alone
    nearest = vehicle_optimum(setup, start, band_deg=2.0)
    assert nearest['success'] and 10.0 < nearest['pitch_deg'] <= 12.0
    assert nearest['pitch_deg'] == pytest.approx(10.625, abs=1e-9)
    closer = replace(setup, target_pitch_deg=nearest['pitch_deg'] - 2.0 / 32)
    assert not vehicle_optimum(closer, start)['success']
    at_nearest = replace(setup, target_pitch_deg=nearest['pitch_deg'])
    assert vehicle_optimum(at_nearest, start)['t_f'] == pytest.approx(nearest['t_f'], rel=1e-9)


def test_a_lookahead_flies_a_replan_latency_within_it_as_none():
    # the nominal paper vehicle, its switch led by half a standard deviation: offline, each
    # replan's answer adopted 0.3 s of mission after its odometry (as a node's arrives) flies
    # as answers adopted at once, when the replans look 0.5 s ahead (paper's lookahead with a
    # lead); planned from the odometry, the latency moves the switch and the surfacing
    with pytest.raises(ValueError, match='replan_latency'):
        MissionSetup(replan_latency=-0.1)
    times = {}
    for lookahead in (None, 0.0):
        for latency in (0.0, 0.3):
            setup = MissionSetup.preset('closed_loop', replan_latency=latency)
            led = replace(setup.guidance, replan_lookahead=lookahead)  # paper's lead: 0.5
            flown = fly_mission(replace(setup, guidance=led))
            assert flown['surfaced'] and abs(flown['pitch_at_surface_deg'] - 10.0) < 0.1
            times[lookahead, latency] = flown['surfacing_time']
    # 22.074 s either way; from the odometry 21.997 s and 22.155 s
    assert times[None, 0.3] == pytest.approx(times[None, 0.0], abs=0.02)
    assert abs(times[0.0, 0.3] - times[0.0, 0.0]) > 0.05
