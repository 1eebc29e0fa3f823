"""
One switch structure's solve: IPSO on the penalised cost over the arc durations, then SLSQP.

:func:`solve_structure` solves one structure (number of switches, first control sign): the
swarm on the penalised cost (Eq. 13, or its exact form) over arc durations, then SLSQP from
the best few distinct personal bests (screened at the swarm's step, the best refined at the
accurate one).  :func:`collapse_arcs` drops zero-length arcs, :func:`embed_schedule` places a
schedule into a structure with more arcs, :func:`verify_arcs` checks an answer on the
adaptive trajectory.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from .batch import propagate_batch
from .ipso import as_generator, ipso_minimize
from .options import SolverOptions
from .screening import screen_arcs
from .slsqp import _StallWatch
from .sqp import penalty_fitness, refine_arcs
from .trajectory import simulate_arcs, simulate_arcs_fixed


__all__ = [
    'solve_structure',
    'collapse_arcs',
    'embed_schedule',
    'verify_arcs',
    'confirm_schedule',
    'reaches_target',
]


#: A structure whose screens all stalled runs its closest ones on under a stall cut this many
#: times as patient (``SolverOptions.rescreen``).
RESCREEN_STALL = 3


def collapse_arcs(arcs, controls, tol: float):
    """Drop arcs no longer than ``tol`` and merge neighbours with equal control."""
    out_arcs, out_controls = [], []
    for dt, u in zip(arcs, controls):
        if dt <= tol:
            continue
        if out_controls and out_controls[-1] == u:
            out_arcs[-1] += dt
        else:
            out_arcs.append(float(dt))
            out_controls.append(float(u))
    return np.asarray(out_arcs), np.asarray(out_controls)


def embed_schedule(arcs, controls, into, zero: float = 0.0, max_zero: int = 2) -> list:
    """
    Return the ways a schedule is one of structure ``into`` with some arcs of zero length.

    Each result (arc durations, s, one per control of ``into``) flies the schedule ``arcs``,
    ``controls``: at most ``max_zero`` of its arcs last ``zero`` s, and an arc of the schedule
    that ``into`` splits in pieces (around zero arcs) is shared between them equally.  A
    structure with one switch more holds its neighbour's schedule with a zero arc first or
    last; one with two more also with a zero arc inside an arc.  Empty: ``into`` cannot hold it.
    """
    arcs = [float(a) for a in arcs]
    controls = [float(c) for c in controls]
    into = [float(c) for c in into]
    found = []

    def extend(i, j, labels):
        # labels[m]: the schedule arc that arc m of ``into`` flies, or None for a zero arc
        if i == len(into):
            if j == len(arcs) - 1 and j in labels:
                found.append(labels)
            return
        if into[i] == controls[j] and (not labels or labels[-1] in (j, None)):
            extend(i + 1, j, labels + [j])  # (a second piece only past a zero arc)
        if j + 1 < len(arcs) and j in labels and into[i] == controls[j + 1]:
            extend(i + 1, j + 1, labels + [j + 1])
        # a zero arc, never two side by side (they hold nothing one does not)
        if labels.count(None) < max_zero and (not labels or labels[-1] is not None):
            extend(i + 1, j, labels + [None])

    if arcs and len(arcs) == len(controls) and len(into) > len(arcs):
        extend(0, 0, [])
    return [
        np.array([zero if j is None else arcs[j] / labels.count(j) for j in labels])
        for labels in found
    ]


def _distinct_starts(positions, costs, count, scale):
    order = np.argsort(costs, kind='stable')
    chosen = []
    for i in order:
        if not np.isfinite(costs[i]):
            continue
        if not chosen or np.all(
            np.max(np.abs(positions[chosen] - positions[i]) / scale, axis=1) > 1e-3
        ):
            chosen.append(i)
        if len(chosen) == count:
            break
    return [positions[i] for i in chosen]


def reaches_target(problem, refined) -> bool:
    """Return whether a refined schedule meets the terminal conditions and the path bounds."""
    return bool(
        np.isfinite(refined.t_f)
        and refined.terminal_error <= problem.terminal_tolerance
        and refined.violation <= 1e-10
    )


def _first_control(problem, controls) -> int:
    """Return +1 or -1 when the first arc is at the upper or lower level, else 0."""
    first = float(controls[0])
    return 1 if first == problem.u_max else (-1 if first == problem.u_min else 0)


def solve_structure(
    problem,
    n_switches: int,
    first_sign: int,
    options: SolverOptions = SolverOptions(),
    rng=None,
    t_max: Optional[float] = None,
    controls=None,
    incumbent=None,
) -> dict:
    """
    IPSO then SLSQP for one structure, with successive cuts; returns a dict.

    The structure is ``n_switches`` alternating levels starting with ``first_sign``, or the
    given ``controls`` (one value per arc, e.g. one of the problem's ``extra_structures``).

    After a feasible answer with final time ``t``, the search is repeated (up to
    ``options.n_cuts`` times) with the cut ``sum(zeta) <= t * (1 - cut_fraction)``,
    which removes that answer's basin so the swarm can only land in a better
    one.  ``t_max`` (s) imposes a cut from the start (e.g. a known incumbent).  ``incumbent``
    (arcs, controls) is a schedule of another structure (the one the cut comes from): where this
    structure holds it with zero arcs added (:func:`embed_schedule`), the first pass screens
    from there too, so that a better schedule just off it (a short pulse) is found whether or
    not a particle came near.

    Keys: ``n_switches``, ``first_control``, ``t_f`` (s, inf if infeasible),
    ``arcs``, ``feasible``, ``terminal_error``, ``swarm_fitness``,
    ``swarm_iterations``, ``nfev``, ``cuts`` (passes run), ``history`` (swarm
    best cost per iteration of the first pass).
    """
    rng = as_generator(rng)
    if controls is None:
        controls = problem.controls(n_switches, first_sign)
    else:
        controls = np.asarray(controls, dtype=float)
        n_switches, first_sign = controls.size - 1, _first_control(problem, controls)
    entry = {
        'n_switches': int(n_switches),
        'first_control': int(first_sign),
        'controls': controls,
        't_f': float('inf'),
        'arcs': None,
        'feasible': False,
        'terminal_error': float('inf'),
        'nfev': 0,
        'cuts': 0,
    }
    cut = t_max
    passes = (
        options.n_cuts + 1 if options.sqp_mode == 'exact' else 1
    )  # a cut needs a feasible answer
    for npass in range(passes):
        embedded = embed_schedule(*incumbent, controls) if incumbent and npass == 0 else []
        found = _structure_pass(problem, controls, options, rng, cut, embedded)
        entry['nfev'] += found.pop('nfev')
        entry['cuts'] = npass + 1
        if npass == 0:
            entry.update(
                swarm_fitness=found['swarm_fitness'],
                swarm_iterations=found['swarm_iterations'],
                history=found['history'],
            )
        if found['refined'] is None:
            break
        r = found['refined']
        if r.t_f < entry['t_f']:
            entry.update(t_f=r.t_f, arcs=r.x, feasible=True, terminal_error=r.terminal_error)
        cut = r.t_f * (1.0 - options.cut_fraction)
    return entry


def _structure_pass(problem, controls, options, rng, t_max, embedded=()):
    k = controls.size
    lo, hi = problem.arc_bounds
    lower, upper = np.full(k, lo), np.full(k, hi)
    exact = options.sqp_mode == 'exact'

    def fitness(positions):
        positions = positions.copy()
        excess = 0.0
        if t_max is not None:
            head = np.sum(positions[:, :-1], axis=1)
            excess = np.maximum(head - t_max, 0.0)
            if options.free_last_arc:  # the last arc is a horizon up to the cut
                positions[:, -1] = np.clip(t_max - head, lo, hi)
        x, viol, last = propagate_batch(
            problem,
            positions,
            controls,
            problem.swarm_step,
            shared_steps=False,
            free_last=options.free_last_arc,
            penalty=options.swarm_penalty_weight,
            penalty_form=options.swarm_penalty,
            threads=options.threads,
        )
        if options.free_last_arc:
            positions[:, -1] = np.maximum(last, lo)
        cost = penalty_fitness(
            problem, x, viol, positions, options.swarm_penalty_weight, options.swarm_penalty
        )
        return cost + options.swarm_penalty_weight * excess, positions

    if k == 1 and options.free_last_arc:
        # One arc that is a horizon: each particle scores the best point of [0, its
        # position], so one even spread of horizons is the whole search (no iterations);
        # under a cut every horizon is the cut itself.
        count = options.n_particles if t_max is None else 1
        horizons = np.linspace(lo, hi, count + 1)[1:, None]
        costs, positions = fitness(horizons)
        costs = np.where(np.isfinite(costs), costs, np.inf)
        starts = [positions, costs]
        nfev, swarm_fitness, swarm_iterations = len(costs), float(np.min(costs)), 0
        history = np.array([swarm_fitness])
        swarm_collapsed = False
    else:
        swarm = _swarm(fitness, lower, upper, options, rng, t_max)
        nfev, starts = swarm.nfev, swarm.starts
        swarm_fitness, swarm_iterations, history = float(swarm.fun), int(swarm.nit), swarm.history
        swarm_collapsed = _one_arc(swarm.x, controls)

    def score(r):
        if exact:
            return r.t_f
        return r.t_f + options.penalty_weight * (r.terminal_error**2 + r.violation)

    def acceptable(r, tol):
        if not np.isfinite(r.t_f) or (t_max is not None and r.t_f > t_max + 1e-9):
            return False
        return (r.terminal_error <= tol and r.violation <= 1e-10) if exact else True

    # Screening (an addition to the paper): a cheap SLSQP at the swarm's step from
    # every distinct personal best, so that a narrow basin found by one particle
    # is not lost; the best few screened points get the accurate refinement.
    # (exact mode: all screens in lockstep, their integrations batched; the same answers)
    screen_starts = [np.clip(z, lower, upper) for z in embedded]
    screen_starts += _distinct_starts(starts[0], starts[1], options.n_screen, upper - lower)
    if options.collapse_screens and swarm_collapsed:
        # the swarm's best is a one-arc near miss (the start flown at one level to its closest
        # point): its particles found no basin, so the screens also start from a fresh spread
        # of arc vectors, even in the total time (up to the cut, or one arc's bound)
        top = t_max if t_max is not None else hi
        spread = rng.spawn(1)[0]  # (the swarm's own stream goes on as without these screens)
        screen_starts += list(_spread(spread, options.collapse_screens, k, top, lower, upper, 1.0))
    screen = {
        'max_iterations': options.screen_iterations,
        't_max': t_max,
        'stall_iterations': options.screen_stall,
        'stall_above': 1e3 * problem.terminal_tolerance,
    }

    def run_screens(points, settings):
        if exact:
            return screen_arcs(problem, controls, points, problem.swarm_step, **settings)
        return [
            refine_arcs(
                problem,
                controls,
                point,
                mode=options.sqp_mode,
                penalty_weight=options.penalty_weight,
                steps=(problem.swarm_step,),
                **settings,
            )
            for point in points
        ]

    screens = run_screens(screen_starts, screen)
    nfev += sum(r.nfev for r in screens)
    screened = [r for r in screens if acceptable(r, 1e3 * problem.terminal_tolerance)]
    if not screened and options.rescreen > 0 and options.screen_stall > 0 and t_max is None:
        # a stalled screen is no proof of infeasibility: where every screen stopped short, the
        # closest stalled ones run on from where they stopped, under a more patient stall cut
        # (not under a cut, where a screen stalls on the cut as often as on the target)
        stalled = sorted(
            (
                r
                for r in screens
                if r.message == _StallWatch.MESSAGE and np.isfinite(r.terminal_error)
            ),
            key=lambda r: r.terminal_error,
        )[: options.rescreen]
        if stalled:
            patient = {**screen, 'stall_iterations': RESCREEN_STALL * options.screen_stall}
            more = run_screens([r.x for r in stalled], patient)
            nfev += sum(r.nfev for r in more)
            screened = [r for r in more if acceptable(r, 1e3 * problem.terminal_tolerance)]
    screened.sort(key=score)
    best = None
    for candidate in _distinct_starts(
        np.array([r.x for r in screened]).reshape(len(screened), k),
        np.array([score(r) for r in screened]),
        options.n_refine,
        upper - lower,
    ):
        refined = refine_arcs(
            problem,
            controls,
            candidate,
            mode=options.sqp_mode,
            penalty_weight=options.penalty_weight,
            t_max=t_max,
            correct=True,
            stall_iterations=options.screen_stall,
            stall_above=10.0 * problem.terminal_tolerance,
            give_up_above=10.0 * problem.terminal_tolerance,
        )
        nfev += refined.nfev
        if acceptable(refined, problem.terminal_tolerance) and (
            best is None or score(refined) < score(best)
        ):
            best = refined
    return {
        'refined': best,
        'nfev': nfev,
        'swarm_fitness': swarm_fitness,
        'swarm_iterations': swarm_iterations,
        'history': history,
    }


def _swarm(fitness, lower, upper, options, rng, t_max):
    """Run IPSO on one structure; ``starts`` (positions, costs) are the points to screen."""
    k = lower.size
    initial = None
    if t_max is not None:  # spread the swarm over the cut simplex sum(zeta) <= t_max
        initial = _spread(rng, options.n_particles, k, t_max, lower, upper)
    swarm = ipso_minimize(
        fitness,
        lower,
        upper,
        n_particles=options.n_particles,
        c1=options.c1,
        c2=options.c2,
        max_iterations=options.max_iterations,
        stall_tol=options.stall_tol,
        stall_iterations=options.stall_iterations,
        velocity_clamp=options.velocity_clamp,
        rng=rng,
        initial_positions=initial,
    )
    swarm.starts = [swarm.state.pbest_position, swarm.state.pbest_cost]
    if initial is not None:  # screen the spread start points too, not only the converged bests
        swarm.starts = [
            np.vstack([swarm.starts[0], initial]),
            np.concatenate([swarm.starts[1], np.full(len(initial), 1e300)]),
        ]
    return swarm


def _spread(rng, count, k, total, lower, upper, even_share=0.0):
    """
    Return ``count`` arc vectors (s) spread over the simplex ``sum <= total`` (s).

    Directions are uniform on the simplex; the first ``even_share`` of the points have their
    total time uniform in [0, ``total``], the others are uniform in the simplex's volume (most
    of them near ``total``).
    """
    u = rng.random(count)
    radius = total * np.where(np.arange(count) < even_share * count, u, u ** (1.0 / k))
    return np.clip(rng.dirichlet(np.ones(k), size=count) * radius[:, None], lower, upper)


def _one_arc(arcs, controls, share: float = 0.05) -> bool:
    """Return True when ``arcs`` is one arc once arcs under ``share`` of its total are dropped."""
    arcs = np.asarray(arcs, dtype=float)
    return collapse_arcs(arcs, controls, share * float(np.sum(arcs)))[0].size <= 1


def verify_arcs(problem, arcs, controls, step=None):
    """
    Check an arc sequence: (trajectory, terminal error, path ok).

    ``step`` None: the adaptive DOP853 integrator (independent of the RK4 the arcs were
    optimised with); a step (s): compiled RK4 at that step, every step checked against the
    path bounds (cheap; use a finer step than the optimisation's).
    """
    if step is None:
        traj = simulate_arcs(problem, arcs, controls)
    else:
        traj = simulate_arcs_fixed(problem, arcs, controls, step)
    err = problem.terminal_error(traj.final_state)
    path_ok = True
    if problem.has_path_bounds:
        lo, hi = problem.path_bound_arrays()
        states = (
            traj.states
            if step is not None
            else traj.sample(np.linspace(0.0, traj.final_time, 2001))
        )
        slack = max(
            1e-6, problem.terminal_tolerance
        )  # the end state itself may miss by the tolerance
        path_ok = bool(np.all(states >= lo - slack) and np.all(states <= hi + slack))
    return traj, err, path_ok


def confirm_schedule(problem, arcs, controls, collapse_tol: float, faster_than: float):
    """
    Return the schedule as the verification confirms it, or ``(None, None, why)``.

    The schedule is collapsed (``collapse_tol``), its last arcs moved onto the verification
    trajectory's target (:func:`~.shooting.correct_final_arcs`), and kept only if it is still
    faster than ``faster_than`` (s) and passes :func:`verify_arcs`.
    """
    from .integrate import DivergenceError
    from .shooting import correct_final_arcs

    kept, kept_controls = collapse_arcs(arcs, controls, collapse_tol)
    fixed = correct_final_arcs(problem, kept_controls, kept)
    if fixed is None or not np.sum(fixed) < faster_than:
        return None, None, 'the polished schedule did not reach the target from the start'
    try:
        _, err, path_ok = verify_arcs(problem, fixed, kept_controls)
    except DivergenceError:
        return None, None, 'the polished schedule diverged'
    if err <= problem.terminal_tolerance and path_ok:
        return fixed, kept_controls, ''
    return None, None, 'the polished schedule did not pass the verification check'
