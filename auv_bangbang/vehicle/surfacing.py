"""
The surfacing task: the minimum-time problem from a start to the nest, and its plans' fins.

:func:`surfacing_problem` is the bang-bang problem of an :class:`~.models.AUVModel` (depth 0
and the target pitch at the end, below the surface before, optionally a pitch bound ridden by
hold arcs); :data:`SURFACING_SEARCH` the structure search it is solved with;
:func:`fin_schedule`, :func:`applied_fin` and :func:`simulate_schedule` turn a schedule into
the fins a controller flies.  Units: SI, radians; degrees where the name says so.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from .dynamics import (
    ABSURD_RATE,
    ABSURD_SPEED,
    applied_fin,
    hold_control,
    HOLD_FIN_STEP,
    hold_pitch,
    is_hold,
    STATE_NAMES,
)
from .models import AUVModel
from ..solver.integrate import DivergenceError
from ..solver.problem import BangBangProblem
from ..solver.trajectory import simulate_arcs


__all__ = [
    'control_label',
    'DEFAULT_MAX_PITCH_DEG',
    'fin_schedule',
    'HOLD_START_BAND_DEG',
    'is_pitch_bound',
    'max_pitch_for',
    'simulate_schedule',
    'SURFACING_SEARCH',
    'default_arc_upper',
    'REPLAN_ARC_FACTOR',
    'replan_arc_upper',
    'surfacing_problem',
]


#: A plan that starts within this of its pitch bound (deg) may exceed it by as much on the way
#: (:func:`surfacing_problem`).  Replanned on REMUS's hold arc from the filtered state (29.99-30.26
#: deg against a 30 deg bound), 14 of 66 replans failed without it and none with 0.1 deg.
HOLD_START_BAND_DEG = 0.25


#: Each model's default pitch bound (deg) of the plans users ask for (:func:`max_pitch_for`):
#: Prestero's REMUS 100 coefficients hold below about 30 deg (its unbounded plans pitch to
#: 53 deg); the paper's case is kept as the paper flies it (35 deg, no bound); Fossen's REMUS
#: holds at 10.5 deg with its fin at the nose-up limit and needs none.
DEFAULT_MAX_PITCH_DEG = {
    'paper': None,
    'paper_literal': None,
    'remus100': 30.0,
    'fossen_remus100': None,
}


def is_pitch_bound(value) -> bool:
    """Return True for a pitch bound setting: None (the model's default) or [0, 90) deg."""
    return value is None or (bool(np.isfinite(value)) and 0.0 <= value < 90.0)


def max_pitch_for(model: str, value=None) -> Optional[float]:
    """
    Return the pitch bound (deg) a plan on ``model`` keeps, or None for none.

    ``value`` None or negative (a ROS parameter's -1): the model's default
    (:data:`DEFAULT_MAX_PITCH_DEG`); 0: no bound; in (0, 90): that bound.  Raises ValueError
    otherwise.
    """
    if value is None or (np.isfinite(value) and value < 0.0):
        return DEFAULT_MAX_PITCH_DEG.get(model)
    if not is_pitch_bound(value):
        raise ValueError(
            f'the pitch bound must be in [0, 90) deg (0: none; negative: the model default), '
            f'got {value}'
        )
    return float(value) or None


def control_label(control) -> str:
    """Return a control value as text: ``-7 deg`` for a fin, ``hold 30 deg`` for a hold arc."""
    if is_hold(control):
        return f'hold {np.rad2deg(float(hold_pitch(control))):g} deg'
    return f'{np.rad2deg(float(control)):+g} deg'


def fin_schedule(dynamics, trajectory, controls, spacing: float = HOLD_FIN_STEP):
    """
    Return the fins a plan applies as steps: (times s, fins rad), each fin held to the next time.

    A fin arc is one step at its start; a hold arc (:func:`hold_control`), whose fin is a law
    of the state, is steps every ``spacing`` s at most, each the law's fin at the middle of the
    step along ``trajectory`` (:class:`~auv_bangbang.solver.trajectory.ArcTrajectory` or any object
    with ``switch_times``, ``final_time`` and ``sample(t)``).  ``dynamics``: the plan's model
    (``AUVModel.dynamics``).
    """
    controls = np.asarray(controls, dtype=float)
    starts = np.concatenate([[0.0], np.asarray(trajectory.switch_times, dtype=float)])
    ends = np.append(starts[1:], trajectory.final_time)
    if starts.size != controls.size:
        raise ValueError('a fin schedule needs one control per arc of the trajectory')
    times, fins = [], []
    for start, end, control in zip(starts, ends, controls):
        if not is_hold(control):
            times.append([start])
            fins.append([control])
            continue
        n = max(1, int(np.ceil((end - start) / spacing - 1e-9)))
        grid = start + (end - start) * np.arange(n) / n
        middle = grid + 0.5 * (end - start) / n
        times.append(grid)
        fins.append(applied_fin(dynamics, trajectory.sample(middle), control))
    return np.concatenate(times), np.concatenate(fins)


def simulate_schedule(model: AUVModel, arcs, fins, start=None):
    """
    Accurate trajectory of a fin schedule (arc durations s, fin angles rad).

    Raises :class:`DivergenceError` if the state leaves the validity box or becomes non-finite.
    """
    x0 = model.start if start is None else np.asarray(start, dtype=float)
    problem = BangBangProblem(
        name=model.name,
        dynamics=model.dynamics,
        x0=x0,
        target=np.zeros(6),
        u_max=model.fin_limit,
        constrained=(5,),
    )
    traj = simulate_arcs(problem, arcs, fins)
    samples = traj.sample(np.linspace(0.0, traj.final_time, 400))
    if np.any(np.abs(samples[:, :2]) > ABSURD_SPEED) or np.any(
        np.abs(samples[:, 2]) > ABSURD_RATE
    ):
        raise DivergenceError(
            f'{model.name}: state left the validity box (|speed| > {ABSURD_SPEED} m/s '
            f'or |q| > {ABSURD_RATE} rad/s)'
        )
    return traj


#: Structure search used for surfacing by the planner and ``tune-pid`` (SolverOptions fields).
#: Surfacing starts nose-up (first fin negative) with one switch, so start there, search up to 3
#: switches, screen 4 personal bests and skip the per-structure cuts (later structures are still
#: cut at the incumbent): about 8x faster than the paper's search from 4 switches, the same answers
#: in the checks (paper from 30/50/80 m, remus100 from 50 m; 6/6 seeds at 50 m).
#: RK4 step (s) of the swarm and the screening SLSQP of the surfacing search: the pitch and
#: heave modes of both models are slow enough that it ranks schedules as a 0.1 s step does
#: (the same optima from 15 to 120 m, with and without a pitch bound), at half the cost.
SURFACING_SWARM_STEP = {'paper': 0.2, 'remus100': 0.25, 'fossen_remus100': 0.25}

#: Longest arc (s) of a surfacing plan from 50 m or less, per model (see
#: :func:`surfacing_problem`): Fossen's REMUS climbs from 50 m in about 200 s.
SURFACING_ARC_UPPER = {'remus100': 100.0, 'fossen_remus100': 300.0}


SURFACING_SEARCH = {
    'initial_switches': 1,
    'max_switches': 3,
    'n_screen': 4,
    'n_cuts': 0,
    'first_signs': (-1, 1),
    # both signs' one-switch structures side by side first: without cuts, one searched without
    # an incumbent costs what it does under one
    'parallel_starts': True,
    # a structure under the cut of a neighbour's schedule also screens from that schedule with
    # zero arcs added: the narrow basins of a short pulse are found without a long swarm
    'screen_incumbent': True,
    # no re-screening of structures whose screens all stalled: several of the surfacing
    # structures cannot reach the surface at all, and running their screens on cost the nominal
    # plans 16-21 % more integrations (paper 1905 -> 2299, remus100 2376 -> 2749) for the same
    # plans
    'rescreen': 0,
    # no multiple-shooting polish: it never improves the planner's one-switch REMUS plan and
    # its pulse search takes seconds
    'shooting_polish': 'off',
    # the benchmarks' remedies for swarms that find no basin and for answers a few ms off a
    # neighbour structure's optimum, off: the planner's search reaches the best known plan
    # from every start of bench_reliability without them, and a replan has milliseconds
    'reinsert_pulses': 'collapsed',
    'reinsert_positions': 6,
    'collapse_screens': 0,
    'revisit_rounds': 0,
}


def default_arc_upper(model_name: str, depth: float) -> float:
    """Return the longest arc (s) of a plan from ``depth`` (m): :data:`SURFACING_ARC_UPPER`."""
    return SURFACING_ARC_UPPER.get(model_name, 30.0) * max(1.0, float(depth) / 50.0)


#: Replans allow arcs this many times as long as a first plan from the same depth
#: (:func:`default_arc_upper`): the vehicle flown may climb far slower than the model's first
#: plan (Fossen's REMUS 100 under a planner on Prestero's: 200 s from 50 m, where the first plan
#: allows 100 s arcs; with 100 s about 60 of its 196 replans failed, with 300 s none).
REPLAN_ARC_FACTOR = 3.0


def replan_arc_upper(model_name: str, depth: float) -> float:
    """Return a replan's longest arc (s) from ``depth`` (m): :data:`REPLAN_ARC_FACTOR` times."""
    return REPLAN_ARC_FACTOR * default_arc_upper(model_name, depth)


def surfacing_problem(
    model: AUVModel,
    depth: float = 50.0,
    pitch_deg: float = 10.0,
    start=None,
    arc_upper=None,
    arc_lower: float = 1e-6,
    target_depth: float = 0.0,
    tolerance=None,
    max_pitch_deg=None,
) -> BangBangProblem:
    """
    Build the minimum-time surfacing problem.

    Minimum-time surfacing: from ``depth`` (m) to z = ``target_depth`` (default 0, the
    surface) with theta = ``pitch_deg``.

    w, q and x are free at the end; depth must stay >= 0 until the end; fin +-fin_limit.
    The start speed is the model's default start unless ``start`` (6 numbers) is given.
    ``arc_lower``/``arc_upper`` (s) bound each arc: upper 30 s for the paper models (the
    paper's), 100 s for REMUS 100, which is about five times slower, 300 s for Fossen's REMUS
    (:data:`SURFACING_ARC_UPPER`), from 50 m or less, and in proportion to the start depth below
    that (REMUS from 120 m needs a 145 s climb).
    ``tolerance``: the allowed terminal error (default 1e-6, both REMUS 1e-4).  ``max_pitch_deg``
    (None: no bound): |theta| stays within it along the whole plan; the structure search then
    also tries
    hold-bang: a hold arc (:func:`hold_control`; the nose-up fin limit until its braking
    curve, then the fin that rides the pitch bound) and the nose-down limit to arrive.
    """
    remus = model.name == 'remus100'
    slow = remus or model.is_fossen  # the REMUS families: 1e-4 terminal tolerance, 0.25 s swarm
    if start is None:
        x0 = model.start.copy()
        x0[5] = depth
    else:
        x0 = np.asarray(start, dtype=float).reshape(-1)
    if x0.size != 6 or not np.all(np.isfinite(x0)):
        raise ValueError('surfacing: the start must be 6 finite numbers [u, w, q, theta, x, z]')
    if arc_upper is None:  # the climb arc grows with the depth to climb
        arc_upper = default_arc_upper(model.name, float(x0[5]))
    if not np.isfinite(pitch_deg) or abs(pitch_deg) >= 60:
        raise ValueError(
            f'surfacing: target pitch must be finite and within +-60 deg, got {pitch_deg}'
        )
    if x0[5] <= 0:
        raise ValueError(
            f'surfacing: the start must be below the surface (depth > 0), got {x0[5]} m'
        )
    if not (np.isfinite(target_depth) and 0.0 <= target_depth < x0[5]):
        raise ValueError(
            f'surfacing: the target depth must be in [0, start depth {x0[5]:g}) m, '
            f'got {target_depth}'
        )
    if not (np.isfinite(arc_lower) and np.isfinite(arc_upper) and 0 < arc_lower < arc_upper):
        raise ValueError(
            f'surfacing: arc bounds must satisfy 0 < lower < upper, got {arc_lower}, {arc_upper}'
        )
    if tolerance is None:
        # REMUS is open-loop unstable in heave-pitch: over ~50 s arcs fixed-step RK4 and
        # DOP853 drift apart by ~3e-5 (m, rad), so its check uses 1e-4 (0.1 mm, 0.006 deg)
        tolerance = 1e-4 if slow else 1e-6
    if not (np.isfinite(tolerance) and tolerance > 0):
        raise ValueError(f'surfacing: the terminal tolerance must be > 0, got {tolerance}')
    path_lower, path_upper, extra = {5: 0.0}, {}, ()
    if max_pitch_deg is not None:
        bound = float(max_pitch_deg)
        if not (np.isfinite(bound) and 0.0 < bound < 90.0):
            raise ValueError(
                f'surfacing: the pitch bound must be in (0, 90) deg, got {max_pitch_deg}'
            )
        if abs(pitch_deg) >= bound:
            raise ValueError(
                f'surfacing: the target pitch ({pitch_deg:g} deg) must lie within the pitch '
                f'bound ({bound:g} deg)'
            )
        b = np.deg2rad(bound)
        # a start beyond the bound (a measured state, replanning) widens the path bound to it,
        # and one riding it (within HOLD_START_BAND_DEG) by that band: the hold law settles
        # onto the bound from the measured rate; the hold arc still aims at the bound itself
        band = np.deg2rad(HOLD_START_BAND_DEG)
        reach = max(b, abs(float(x0[3])))
        if abs(float(x0[3])) > b - band:
            reach += band
        path_lower[3], path_upper[3] = -reach, reach
        lim = model.fin_limit
        extra = ((hold_control(b), lim),)
    deg = 180.0 / np.pi
    return BangBangProblem(
        name=f'surfacing-{model.name}',
        dynamics=model.dynamics,
        x0=x0,
        target=(0, 0, 0, np.deg2rad(pitch_deg), 0, target_depth),
        constrained=(3, 5),
        u_max=model.fin_limit,
        arc_bounds=(arc_lower, arc_upper),
        path_lower=path_lower,
        path_upper=path_upper,
        extra_structures=extra,
        state_names=STATE_NAMES,
        state_units=('m/s', 'm/s', 'deg/s', 'deg', 'm', 'm'),
        state_scale=(1, 1, deg, deg, 1, 1),
        control_name='fin',
        control_scale=deg,
        control_unit='deg',
        terminal_tolerance=float(tolerance),
        swarm_step=SURFACING_SWARM_STEP['remus100' if slow else 'paper'],
        accurate_step=2e-3 if remus else 5e-3,
        # REMUS is open-loop unstable: its unbounded optimum rides an unstable pitch
        # equilibrium for most of the climb, which single shooting cannot resolve (see
        # .shooting); a bounded plan rides the bound on a hold arc, whose law holds the pitch
        # (from 50 m at 30 deg the polish ran 70 s to its iteration limit and found nothing)
        shooting_segment=5.0 if remus and max_pitch_deg is None else None,
        description=f'{model.description}: from {x0[5]:g} m to {target_depth:g} m at '
        f'{pitch_deg:g} deg pitch'
        + ('' if max_pitch_deg is None else f', |pitch| <= {float(max_pitch_deg):g} deg'),
    )
