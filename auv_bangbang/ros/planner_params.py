"""
``planner_node``'s parameters: the vehicle, the goal, the guidance, the search.

The guidance is a preset and its research options.  Declared with descriptors and ranges by
:class:`~auv_bangbang.ros.common.ParameterSet`; the guidance's options default to the chosen
preset's values (:mod:`auv_bangbang.guidance.presets`), so ``ros2 param get`` shows what flies.
"""

from __future__ import annotations

import math

from .common import AUTOSTART, Param
from .model_params import model_from_parameters, MODEL_PARAMS
from ..guidance.planning import PLANNER_SEARCH
from ..guidance.presets import (
    DEFAULT_GUIDANCE,
    ESTIMATORS,
    final_arc_margin_deg,
    GUIDANCE,
    guidance_settings,
    GuidanceSettings,
)
from ..vehicle.truth import DEFAULT_NOISE


__all__ = ['PLANNER_PARAMS', 'GUIDANCE_PARAM', 'check_planner', 'guidance_from_parameters']


def _preset(field: str, encode=None):
    """Return a ``default_from``: the chosen guidance preset's value of ``field``."""

    def default(values):
        value = getattr(guidance_settings(values['guidance']), field)
        return value if encode is None else encode(value)

    return default


#: The guidance preset: the same names as the launch file's, the demo's and the campaigns'.
GUIDANCE_PARAM = Param(
    'guidance',
    DEFAULT_GUIDANCE,
    'Guidance preset: open_loop (plan once, the paper) or closed_loop (replan every second '
    'from the Kalman-filtered state, on what the filter learns); research variants in '
    'docs/guidance.md.  The options below default to its values.',
    choices=GUIDANCE,
    read_only=True,
)

GUIDANCE_PARAMS = (
    GUIDANCE_PARAM,
    Param(
        'replan_period',
        0.0,
        'Receding horizon: replan the plan in force from the latest odometry every this many '
        's of mission time (warm-started, the search as fallback); 0 = plan once.',
        0.0,
        600.0,
        default_from=_preset('replan_period'),
    ),
    Param(
        'replan_freeze',
        3.0,
        'No replans in the last this many s before the planned surfacing.',
        0.0,
        600.0,
        default_from=_preset('replan_freeze'),
    ),
    Param(
        'estimator',
        'none',
        'What replans start from and plan on: none (the odometry, the nominal model), kalman '
        '(the Kalman filter of the state, disturbance, current and constants) or constants '
        '(research: docs/guidance.md).',
        choices=ESTIMATORS,
        read_only=True,
        default_from=_preset('estimator'),
    ),
    Param(
        'state_filter',
        False,
        'With estimator none or constants: replans start from a Kalman filter of the state '
        '(kalman always does).',
        read_only=True,
        default_from=_preset('state_filter'),
    ),
    Param(
        'filter_odom_noise',
        list(DEFAULT_NOISE),
        "The Kalman filter's odometry noise, standard deviations [depth m, pitch rad, u m/s, "
        "w m/s, q rad/s, x m] (sim_node's odom_noise order).",
        0.0,
        100.0,
        read_only=True,
    ),
    Param(
        'disturbance_walk',
        0.01,
        "How fast the Kalman filter's disturbance may change: random-walk spread of u', w' "
        "(m/s^2) and q' (rad/s^2) per square-root second; -1 = model default (remus100 "
        '0.003, others 0.01).',
        -1.0,
        10.0,
        read_only=True,
        default_from=_preset('disturbance_walk', lambda v: -1.0 if v is None else v),
    ),
    Param(
        'current_walk',
        1e-2,
        'The Kalman filter estimates the water current [north, down] (m/s), a random walk of '
        'this spread (m/s per square-root second), and replans plan in it; 0 = none.',
        0.0,
        1.0,
        read_only=True,
        default_from=_preset('current_walk'),
    ),
    Param(
        'estimate_constants',
        'auto',
        "The Kalman filter estimates the model's uncertain constants as states and replans "
        "plan on them; auto: the model's default (on).",
        choices=('auto', 'on', 'off'),
        read_only=True,
        default_from=_preset(
            'estimate_constants', lambda v: 'auto' if v is None else ('on' if v else 'off')
        ),
    ),
    Param(
        'attribute_disturbance',
        True,
        "Without the constants estimated, replans explain the Kalman filter's disturbance by "
        "changes of the model's uncertain constants at the filter's state and fin.",
        read_only=True,
        default_from=_preset('attribute_disturbance'),
    ),
    Param(
        'estimator_window',
        30.0,
        'Odometry the research constants estimator uses (s of mission time).',
        1.0,
        600.0,
        read_only=True,
        default_from=_preset('estimator_window'),
    ),
    Param(
        'observer_fin_source',
        'joint_states',
        "The estimator's fin: joint_states (auv/joint_states, the stamped fin feedback, "
        'joint fin_joint) or fin_cmd (the latest auv/fin_cmd, for a vehicle without fin '
        'feedback).',
        choices=('joint_states', 'fin_cmd'),
        read_only=True,
    ),
    Param('fin_joint', 'stern_plane', 'Joint name of the fin on auv/joint_states.'),
    Param(
        'final_arc_margin_deg',
        -1.0,
        'Replans plan the last arc this far inside the fin limit (deg), so the PID keeps '
        'authority in the final approach; -1 = model default (paper 0, remus100 3).',
        -1.0,
        10.0,
        default_from=_preset('final_arc_margin_deg', lambda v: -1.0 if v is None else v),
    ),
    Param(
        'pitch_relax_deg',
        0.0,
        'When no replan reaches the target pitch, aim at the nearest pitch that can be reached, '
        'up to this far off (deg), rather than keep the plan in force; 0 = never.',
        0.0,
        30.0,
        default_from=_preset('pitch_relax_deg'),
    ),
    Param(
        'replan_hold_bandwidth',
        0.0,
        "Bandwidth (rad/s) of the replans' hold-arc pitch law: lower enters the pitch bound "
        "more gently from a state a little off it; 0 = the first plan's (2).",
        0.0,
        100.0,
        default_from=_preset('replan_hold_bandwidth'),
    ),
    Param(
        'replan_global',
        'auto',
        'Replans also run the global search when the warm start succeeds and keep the faster '
        "plan; auto: the model's default (on for paper, off for remus100).",
        choices=('auto', 'on', 'off'),
        default_from=_preset(
            'replan_global', lambda v: 'auto' if v is None else ('on' if v else 'off')
        ),
    ),
    Param(
        'first_arc_relax_deg',
        -1.0,
        "Replans on the plan's first, nose-up arc aim at the nearest reachable pitch up to this "
        'far off (deg) when the target is out of reach; -1 = model default (paper 8, else 0).',
        -1.0,
        30.0,
        default_from=_preset('first_arc_relax_deg', lambda v: -1.0 if v is None else v),
    ),
    Param(
        'switch_lead',
        -1.0,
        'Replans advance the first switch by this many standard deviations of its time, as the '
        "Kalman filter's constants leave it, until the fin has been nose-down; -1 = model "
        'default (paper 0.5, else 0: off).',
        -1.0,
        5.0,
        default_from=_preset('switch_lead', lambda v: -1.0 if v is None else v),
    ),
    Param(
        'replan_lookahead',
        -1.0,
        'Replans start from the state the plan in force reaches this long (s of mission time) '
        'after the odometry, and fly that stretch of it first: a solve that answers within it '
        'is flown as planned (1.25 times the latency of the latest answers where longer); -1 = '
        'model default (paper 0.5 when the switch is led, else 0: from the odometry).',
        -1.0,
        10.0,
        default_from=_preset('replan_lookahead', lambda v: -1.0 if v is None else v),
    ),
)

PLANNER_PARAMS = MODEL_PARAMS + (
    Param('target_depth', 0.0, 'Nest depth (m): the default goal.', 0.0, 1000.0),
    Param('target_pitch_deg', 10.0, 'Pitch at the nest (deg): the default goal.', -45.0, 45.0),
    Param('path_spacing', 0.1, 'Time between poses of the returned path (s).', 0.005, 5.0),
    Param('world_frame', 'odom_ned', 'Frame of the plan and of given start poses.'),
    Param(
        'surface_pitch_tolerance_deg',
        2.0,
        'The Surface action succeeds when the vehicle surfaces within this (deg) of the target '
        'pitch (else it aborts off target).',
        0.0,
        45.0,
    ),
    Param(
        'surface_depth',
        0.0,
        'Depth (m) at or above which the Surface action counts the vehicle as surfaced.',
        -10.0,
        10.0,
    ),
    Param(
        'mission_give_up_factor',
        2.0,
        'A Surface mission times out this many times the planned duration of the plan in force '
        '(plus 10 s) after its start.',
        1.0,
        100.0,
    ),
    Param(
        'mission_odom_timeout',
        3.0,
        'A Surface mission aborts (odometry lost) after this long without odometry (s of wall '
        'time).',
        0.1,
        600.0,
    ),
    Param(
        'odom_wait',
        5.0,
        'A plan from the live state asked for before the first odometry waits this long '
        'for it (s of wall time), then fails with the reason.',
        0.0,
        600.0,
    ),
    *GUIDANCE_PARAMS,
    Param(
        'max_pitch_deg',
        -1.0,
        'Plans keep |pitch| within this (deg) all the way, riding the bound on a hold arc '
        "where it is active; 0 = no bound; -1 = the model's default (remus100: 30, paper: none).",
        -1.0,
        89.0,
    ),
    Param(
        'plan_fin_margin_deg',
        0.0,
        'Every plan uses the fin limit less this (deg); the PID still has the whole limit.',
        0.0,
        10.0,
    ),
    Param('n_particles', PLANNER_SEARCH['n_particles'], 'IPSO swarm size.', 2, 1000),
    Param('c1', PLANNER_SEARCH['c1'], 'IPSO cognitive coefficient.', 0.0, 4.0),
    Param('c2', PLANNER_SEARCH['c2'], 'IPSO social coefficient.', 0.0, 4.0),
    Param('arc_lower', 1e-6, 'Lower bound of every arc duration (s).', 0.0, 10.0),
    Param(
        'arc_upper',
        0.0,
        'Upper bound of every arc duration (s); 0 = model default (paper 30, remus100 100, '
        'from 50 m; in proportion to the start depth below).',
        0.0,
        1000.0,
    ),
    Param(
        'initial_switches',
        PLANNER_SEARCH['initial_switches'],
        'Initial guess of the number of switches (paper Step 1).',
        0,
        20,
    ),
    Param(
        'max_switches',
        PLANNER_SEARCH['max_switches'],
        'Largest number of switches searched.',
        0,
        20,
    ),
    Param(
        'stall_tol',
        PLANNER_SEARCH['stall_tol'],
        'Swarm stops when the best cost changes less than this ...',
        0.0,
        1.0,
    ),
    Param(
        'stall_iterations',
        PLANNER_SEARCH['stall_iterations'],
        '... over this many iterations.',
        1,
        1000,
    ),
    Param(
        'max_iterations',
        PLANNER_SEARCH['max_iterations'],
        'Swarm iteration limit per structure.',
        1,
        10000,
    ),
    Param(
        'first_signs',
        [float(v) for v in PLANNER_SEARCH['first_signs']],
        'First control signs to search, in order (-1: nose-up fin first).',
    ),
    Param(
        'n_screen',
        PLANNER_SEARCH['n_screen'],
        'Personal bests screened by a cheap SLSQP per structure.',
        1,
        1000,
    ),
    Param(
        'n_cuts',
        PLANNER_SEARCH['n_cuts'],
        "Successive cuts per structure (searches below the structure's answer).",
        0,
        10,
    ),
    Param(
        'solver_threads',
        2,
        'Threads the structure search runs on (the same plans; capped at the cores).',
        1,
        64,
    ),
    Param(
        'seed', 0, 'Random seed of every solve (same request and seed -> same plan).', 0, 2**31 - 1
    ),
    Param(
        'time_budget',
        PLANNER_SEARCH['time_budget'],
        'Wall-time budget of one solve (s); the structure search stops there.',
        0.1,
        3600.0,
    ),
    AUTOSTART,
)


def guidance_from_parameters(values: dict) -> GuidanceSettings:
    """Return the guidance settings the parameters ``values`` give (ValueError: the reason)."""
    margin = values['final_arc_margin_deg']
    return GuidanceSettings(
        replan_period=values['replan_period'],
        replan_freeze=values['replan_freeze'],
        estimator=values['estimator'],
        state_filter=values['state_filter'],
        disturbance_walk=None if values['disturbance_walk'] <= 0 else values['disturbance_walk'],
        current_walk=values['current_walk'],
        estimate_constants={'auto': None, 'on': True, 'off': False}[values['estimate_constants']],
        attribute_disturbance=values['attribute_disturbance'],
        estimator_window=values['estimator_window'],
        final_arc_margin_deg=None if margin < 0 else margin,
        pitch_relax_deg=values['pitch_relax_deg'],
        replan_hold_bandwidth=values['replan_hold_bandwidth'],
        replan_global={'auto': None, 'on': True, 'off': False}[values['replan_global']],
        first_arc_relax_deg=None if values['first_arc_relax_deg'] < 0 else values[
            'first_arc_relax_deg'
        ],
        switch_lead=None if values['switch_lead'] < 0 else values['switch_lead'],
        replan_lookahead=None if values['replan_lookahead'] < 0 else values['replan_lookahead'],
    )


def check_planner(values: dict) -> None:
    """Check a combination of planner parameters; ValueError with the reason."""
    model_from_parameters(values)
    if values['arc_upper'] and values['arc_upper'] <= values['arc_lower']:
        raise ValueError('arc_upper must be 0 (model default) or above arc_lower')
    if values['initial_switches'] > values['max_switches']:
        raise ValueError('initial_switches must not exceed max_switches')
    limit = values['fin_limit_deg']
    for name in ('plan_fin_margin_deg', 'final_arc_margin_deg'):
        if final_arc_margin_deg(values['model'], values[name]) >= limit:
            raise ValueError(f'{name} must be below fin_limit_deg ({limit:g})')
    signs = values['first_signs']
    if not signs or any(v not in (-1.0, 1.0) for v in signs) or len(set(signs)) != len(signs):
        raise ValueError(f'first_signs must list -1 and/or 1 once each, got {signs}')
    noise = values['filter_odom_noise']
    if len(noise) != 6 or not all(math.isfinite(v) and v >= 0 for v in noise):
        raise ValueError(
            f'filter_odom_noise must hold 6 standard deviations >= 0, got {list(noise)}'
        )
    guidance_from_parameters(values)
