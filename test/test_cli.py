"""The auv-bangbang command line, run as a user would."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest


CLI = [sys.executable, '-m', 'auv_bangbang.tools.cli']


def run(*args):
    return subprocess.run(
        CLI + list(args), capture_output=True, text=True, timeout=300, env=dict(os.environ)
    )


def test_solve_json_contract():
    out = run('solve', 'rayleigh', '--seed', '1', '--json')
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    for key in (
        't_f',
        'arcs',
        'switch_times',
        'first_control',
        'terminal_error',
        'success',
        'wall_time',
        'structures',
    ):
        assert key in data
    assert data['success'] and abs(data['t_f'] - 3.6681734) < 1e-4
    assert data['first_control'] == 1 and len(data['arcs']) == 3


def test_solve_text_with_x0_and_plot(tmp_path):
    png = tmp_path / 'vdp.png'
    out = run('solve', 'vanderpol', '--x0', '1,1', '--plot', str(png))
    assert out.returncode == 0, out.stderr
    assert 't_f (s): 3.0952' in out.stdout and 'switch times' in out.stdout
    assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b'\x89PNG'


@pytest.mark.parametrize(
    'args, words',
    [
        (['solve', 'pendulum'], 'pendulum'),
        (['solve', 'f8', '--x0', '0.1,0'], '3 components'),
        (['solve', 'vanderpol', '--x0', 'nan,1'], 'finite'),
        (['solve', 'vanderpol', '--options', '/no/such/file.yaml'], 'cannot read'),
    ],
)
def test_invalid_input_exits_nonzero_with_one_line(args, words):
    out = run(*args)
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and words in lines[0]


def test_plan_surfacing_json_paper_model():
    out = run('plan-surfacing', '--model', 'paper', '--depth', '50', '--json')
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data['success'] and len(data['arcs']) == 2 and data['first_control'] == -1
    assert abs(data['t_f'] - 21.87) < 0.05 and data['structures']
    samples = data['samples']
    t, state, fin = np.array(samples['t']), np.array(samples['state']), samples['fin_deg']
    assert (
        t[0] == 0.0 and t[-1] == pytest.approx(data['t_f']) and np.all(np.diff(t) <= 0.01 + 1e-12)
    )
    assert data['switch_times'][0] in samples['t']  # the switch instant itself is a sample
    k = samples['t'].index(data['switch_times'][0])
    assert fin[k - 1] == pytest.approx(-7.0) and fin[k] == pytest.approx(7.0)  # held from t on
    assert state.shape == (t.size, 6) and state[0][5] == pytest.approx(50.0)
    assert abs(state[-1][5]) < 1e-5 and math.degrees(state[-1][3]) == pytest.approx(10.0, abs=1e-3)


def test_plan_surfacing_rejects_bad_depth():
    out = run('plan-surfacing', '--depth', '-3')
    assert out.returncode == 2 and 'below the surface' in out.stderr


def test_a_negative_vector_is_taken_in_the_natural_form():
    spaced = run('solve', 'vanderpol', '--x0', '-1,-0.5', '--json')
    assert spaced.returncode == 0, spaced.stderr
    data = json.loads(spaced.stdout)
    assert data['success'] and data['problem'] == 'vanderpol'
    joined = run('solve', 'vanderpol', '--x0=-1,-0.5', '--json')
    assert json.loads(joined.stdout)['t_f'] == data['t_f']


@pytest.mark.parametrize(
    'args, words',
    [
        (['demo', '--truth-constants', 'M_uud*0.9'], 'unknown constant'),
        (['demo', '--model', 'remus100', '--current', '0,0.1,0'], 'NORTH,DOWN'),
        (['demo', '--latency', '-1'], 'latency'),
        (['demo', '--gains', '-3,0'], 'KP,KI,KD'),
    ],
)
def test_demo_truth_options_are_checked_before_any_node_starts(args, words):
    out = run(*args)
    assert out.returncode == 2 and words in out.stderr, out.stderr


def test_demo_flies_given_gains_as_a_campaign_does():
    from auv_bangbang.tools.cli import build_parser
    from auv_bangbang.tools.cli.demo import _demo_controller

    parser = build_parser()
    mode, tune, pid = _demo_controller(parser.parse_args(['demo', '--gains=-5,0,0']))
    assert (mode, tune) == ('feedforward_pid', False)
    assert pid == {'kp': -5.0, 'ki': 0.0, 'kd': 0.0, 'reference_rate': True}
    assert _demo_controller(parser.parse_args(['demo', '--gains=-3,0,0', '--mode', 'pid']))[0] == (
        'pid'
    )
    # the default guidance, closed_loop, flies its own controller: the low-gain loop on the
    # filtered pitch (given gains keep the filter: pid_node's default is the guidance's)
    closed = {
        'mode': 'feedforward_pid',
        'kp': -3.0,
        'ki': 0.0,
        'kd': 0.0,
        'reference_rate': True,
        'pitch_filter_tau': 2.0,
    }
    assert _demo_controller(parser.parse_args(['demo'])) == ('feedforward_pid', False, closed)
    # open_loop, the paper's scheme, tunes a PID on the plan; --no-tune flies its fixed gains
    open_loop = parser.parse_args(['demo', '--guidance', 'open_loop'])
    assert _demo_controller(open_loop) == ('auto', True, {})
    fixed = parser.parse_args(['demo', '--guidance', 'open_loop', '--no-tune'])
    assert _demo_controller(fixed)[:2] == ('pid', False)
    assert _demo_controller(fixed)[2]['kp'] == pytest.approx(-313.2759)


def test_plan_surfacing_with_a_pitch_bound_rides_it_on_a_hold_arc():
    out = run('plan-surfacing', '--model', 'remus100', '--max-pitch-deg', '30', '--json')
    assert out.returncode == 0, out.stderr
    data = json.loads(out.stdout)
    assert data['success'] and 71.60 <= data['t_f'] <= 71.60 * 1.005
    samples = data['samples']
    t, state, fin = (np.array(samples[k]) for k in ('t', 'state', 'fin_deg'))
    assert np.all(np.diff(t) <= 0.01 + 1e-12) and data['switch_times'][0] in samples['t']
    assert np.degrees(state[:, 3]).max() <= 30.0 + 1e-3
    assert np.all(np.abs(fin) <= 7.0 + 1e-9)  # the hold arc's fin, not its code
    riding = (t > 20.0) & (t < 50.0)
    assert np.all(np.abs(fin[riding] + 5.32) < 0.1)
    text = run('plan-surfacing', '--model', 'remus100')  # 30 deg: remus100's default bound
    assert 'controls [hold 30 deg, +7 deg]' in text.stdout


def test_a_pitch_bound_below_the_target_pitch_is_refused():
    out = run('plan-surfacing', '--max-pitch-deg', '5')
    assert out.returncode == 2 and 'within the pitch bound' in out.stderr
