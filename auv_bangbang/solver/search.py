"""
IPSO-SQP time-optimal bang-bang solver with the paper's structure search.

:func:`solve_bangbang` runs the paper's Steps 1-7 over the number of switches for both first
control signs (in waves of structures that may run on several threads), each structure solved
by :func:`~.structure.solve_structure`, and searches again the structures a loose cut spread
thin; it collapses zero-length arcs, polishes the collapsed answer with SLSQP, looks for pulses
inserted into it and into the runner-up (:func:`~.reinsert.reinsert_pulses`) and verifies it
with an adaptive high-accuracy integrator.  Its settings
and answer are :class:`~.options.SolverOptions` and :class:`~.options.BangBangResult`.
"""

from __future__ import annotations

from dataclasses import replace
import time
from typing import Optional

import numpy as np

from .batch import thread_pool
from .integrate import DivergenceError
from .ipso import as_generator
from .options import BangBangResult, SolverOptions
from .reinsert import reinsert_pulses
from .sqp import refine_arcs
from .structure import (
    _first_control,
    collapse_arcs,
    confirm_schedule,
    reaches_target,
    solve_structure,
    verify_arcs,
)


__all__ = ['solve_bangbang', 'SolverOptions', 'BangBangResult']


def _sign_search(sign: int, options: SolverOptions):
    """
    Run Steps 2-7 of the paper for one first control sign, as a coroutine.

    It yields the structures ``(n_switches, sign)`` it needs and is sent their entries (None
    for one the time budget stopped); it returns the best entry (None when the first was not
    run).  The start's neighbours (one switch fewer and one more) are asked for with the start
    itself, since they are searched whatever the start finds; each further ring only when the
    last one improved on the best.
    """
    n0, top = options.initial_switches, options.max_switches

    def ring(i):
        return [(n, sign) for n in (n0 - i, n0 + i) if 0 <= n <= top]

    first, *neighbours = yield [(n0, sign)] + ring(1)
    best, i = first, 1
    while best is not None:
        candidates = [e for e in neighbours if e is not None and e['feasible']]
        if not candidates:
            break
        challenger = min(candidates, key=lambda e: e['t_f'])
        if not challenger['t_f'] < best['t_f'] - options.improve_tol:
            break
        best, i = challenger, i + 1
        if not ring(i):
            break
        neighbours = yield ring(i)
    return best


def _search_structures(problem, options: SolverOptions, generator, started: float):
    """
    Search the switch structures in waves; returns ``(tried, per_sign, budget_hit)``.

    The problem's extra structures come first, then each first sign's search
    (:func:`_sign_search`).  Until one structure is feasible the structures are searched one at
    a time (with ``parallel_starts``, the signs' starts in one wave first); then each wave
    holds every structure asked for so far, all cut at the best final
    time found before the wave (an improvement must beat it by ``cut_fraction``).  With
    ``options.threads`` > 1 a wave's structures run on that many threads, each swarm on one;
    every structure has its own random stream (spawned from ``generator`` in the wave's order),
    so the answer does not depend on the thread count.  On one thread, a wave past the time
    budget starts no more of its structures.  Once the searches have ended, the
    structures last searched under a cut (or ending at a time) more than ``revisit_gap`` above
    the best, or without a cut and finding nothing, are searched again under the best's cut
    (``revisit_rounds``).  ``tried`` maps each
    key searched (``(n_switches, sign)`` or ``('extra', controls)``) to its entry, in the order
    searched.
    """
    tried: dict = {}
    done: dict = {}
    budget_hit = False
    exact = options.sqp_mode == 'exact'
    searches = {sign: _sign_search(sign, options) for sign in options.first_signs}
    asked = {sign: search.send(None) for sign, search in searches.items()}
    starts = {keys[0] for keys in asked.values()}
    extras = {('extra', tuple(c)): np.asarray(c, dtype=float) for c in problem.extra_structures}
    pending = list(extras) + [key for keys in asked.values() for key in keys]
    best: dict = {}

    def arc_count(key):
        return extras[key].size if key in extras else key[0] + 1

    def search(key, cut, incumbent, rng, threads):
        n, sign = (None, None) if key in extras else key
        run_options = options if threads == options.threads else replace(options, threads=threads)
        entry = solve_structure(
            problem,
            n,
            sign,
            run_options,
            rng,
            t_max=cut,
            controls=extras.get(key),
            incumbent=incumbent,
        )
        entry['cut'] = cut
        return entry

    def run_wave(wave, leader):
        cut = None if leader is None else leader['t_f'] * (1.0 - options.cut_fraction)
        incumbent = None
        if leader is not None and options.screen_incumbent:
            incumbent = collapse_arcs(leader['arcs'], leader['controls'], options.collapse_tol)
        streams = dict(zip(wave, generator.spawn(len(wave))))
        if len(wave) > 1 and options.threads > 1:
            # the most arcs (the longest searches) first, so the threads end together
            longest_first = sorted(wave, key=arc_count, reverse=True)
            runs = thread_pool(options.threads).map(
                lambda key: search(key, cut, incumbent, streams[key], 1), longest_first
            )
            return dict(zip(longest_first, runs))
        entries = {}
        for key in wave:  # out of time, the wave's other structures are left untried
            if entries and out_of_time():
                break
            entries[key] = search(key, cut, incumbent, streams[key], options.threads)
        return entries

    def out_of_time():
        return (
            options.time_budget is not None
            and time.perf_counter() - started > options.time_budget
        )

    while pending:
        found = [e for e in tried.values() if e['feasible']]
        if found:
            wave = pending
        elif options.parallel_starts:
            wave = [key for key in pending if key in starts or key in extras] or pending[:1]
        else:
            wave = pending[:1]
        if out_of_time():
            budget_hit = True
            done.update((key, None) for key in wave)
        else:
            leader = min(found, key=lambda e: e['t_f']) if found and exact else None
            entries = run_wave(wave, leader)
            for key in wave:
                if key in entries:
                    tried[key] = done[key] = entries[key]
                else:
                    budget_hit = True
                    done[key] = None
        pending = [key for key in pending if key not in done]
        for sign in list(asked):
            if any(key not in done for key in asked[sign]):
                continue
            try:
                asked[sign] = searches[sign].send([done[key] for key in asked[sign]])
            except StopIteration as stop:
                del asked[sign]
                best[sign] = stop.value
            else:
                pending += asked[sign]
    revisited = {}
    for _ in range(options.revisit_rounds if exact and not budget_hit else 0):
        # a structure searched under a cut far looser than the best time found since (or under
        # none, over the whole arc box) has had its swarm spread over a simplex mostly slower
        # than that best: searched again under the best's cut, a narrow basin below it gets the
        # particles a loose cut spread thin
        found = [e for e in tried.values() if e['feasible']]
        if not found or out_of_time():
            break
        leader = min(found, key=lambda e: e['t_f'])
        loose = leader['t_f'] * (1.0 + options.revisit_gap)
        wave = [
            key
            for key, e in tried.items()
            if (e['t_f'] if e['feasible'] else _loosest(e['cut'])) > loose
            and revisited.get(key, np.inf) > loose
        ]
        if not wave:
            break
        entries = run_wave(wave, leader)
        for key in entries:
            again, before = entries[key], tried[key]
            revisited[key] = leader['t_f']
            again['nfev'] += before['nfev']
            if not (again['feasible'] and again['t_f'] < before['t_f']):
                before['nfev'] = again['nfev']
                continue
            tried[key] = again
    per_sign = {('extra', i): done.get(key) for i, key in enumerate(extras)}
    per_sign.update((sign, best.get(sign)) for sign in searches)
    per_sign.update((('revisit', key), tried[key]) for key in revisited)
    per_sign = {key: entry for key, entry in per_sign.items() if entry is not None}
    return tried, per_sign, budget_hit


def _loosest(cut) -> float:
    """Return a structure search's cut (s), infinite for a search without one."""
    return np.inf if cut is None else float(cut)


def solve_bangbang(
    problem, *, options: Optional[SolverOptions] = None, seed=None, rng=None, **overrides
) -> BangBangResult:
    """
    Minimum-time bang-bang control of ``problem`` by IPSO-SQP with structure search.

    ``seed`` (int) or ``rng`` (``numpy.random.Generator``) makes the run
    reproducible.  Keyword ``overrides`` replace fields of ``options``
    (e.g. ``sqp_mode="penalty"``, ``first_signs=(1,)``).
    """
    started = time.perf_counter()
    options = replace(options or SolverOptions(), **overrides)
    generator = as_generator(rng if rng is not None else seed)
    tried, per_sign, budget_hit = _search_structures(problem, options, generator, started)
    exact = options.sqp_mode == 'exact'

    structures = [
        {
            'n_switches': e['n_switches'],
            'first_control': e['first_control'],
            'controls': e['controls'].tolist(),
            't_f': e['t_f'],
            't_max': e['cut'],
            'feasible': e['feasible'],
            'terminal_error': e['terminal_error'],
            'swarm_fitness': e['swarm_fitness'],
            'swarm_iterations': e['swarm_iterations'],
            'nfev': e['nfev'],
        }
        for e in tried.values()
    ]
    nfev = sum(e['nfev'] for e in tried.values())
    feasible = [e for e in per_sign.values() if e['feasible']]
    if not feasible:
        reason = (
            'time budget exhausted before a feasible structure was found'
            if budget_hit
            else (
                'no switch structure reached the target within the arc bounds '
                f'(tried {len(tried)} structures, up to {options.max_switches} switches)'
            )
        )
        return _failure(problem, reason, structures, nfev, started, seed)
    winner = min(feasible, key=lambda e: e['t_f'])
    arcs, controls = collapse_arcs(winner['arcs'], winner['controls'], options.collapse_tol)
    if arcs.size == 0:
        return _failure(
            problem,
            'the answer has no arc longer than collapse_tol',
            structures,
            nfev,
            started,
            seed,
        )
    arcs, controls, more = _polish_and_pulses(problem, winner, arcs, controls, options)
    nfev += more
    if options.reinsert_pulses == 'always' and exact and problem.shooting_segment is None:
        # the pulses behind the runners-up too: a neighbour structure's optimum can lie a pulse
        # away from a slower answer and not from the fastest
        close = winner['t_f'] * (1.0 + options.runner_up_gap)
        runners_up = sorted(
            (e for e in tried.values() if e['feasible'] and e is not winner and e['t_f'] <= close),
            key=lambda e: e['t_f'],
        )
        for entry in runners_up[: options.reinsert_runners_up]:
            other, other_controls = collapse_arcs(
                entry['arcs'], entry['controls'], options.collapse_tol
            )
            same = other_controls.size == controls.size and np.all(other_controls == controls)
            if other.size == 0 or (same and np.allclose(other, arcs, atol=1e-6)):
                continue
            other, other_controls, more = _polish_and_pulses(
                problem, entry, other, other_controls, options
            )
            nfev += more
            if np.sum(other) < np.sum(arcs) - options.improve_tol:
                arcs, controls = other, other_controls
    shooting = None
    if problem.shooting_segment is not None and exact and options.shooting_polish != 'off':
        deadline = None if options.time_budget is None else started + options.time_budget
        arcs, controls, shooting = _shooting_polish(problem, arcs, controls, options, deadline)
        nfev += shooting['nfev']
    try:
        traj, err, path_ok = verify_arcs(problem, arcs, controls)
    except DivergenceError as exc:
        return _failure(problem, str(exc), structures, nfev, started, seed)
    success = (
        bool(err <= problem.terminal_tolerance and path_ok)
        if options.sqp_mode == 'exact'
        else bool(path_ok)
    )
    if options.sqp_mode == 'penalty':
        message = f'penalty mode: terminal error {err:.3g} (biased by the penalty)'
    elif success:
        message = (
            'time-optimal bang-bang control found'
            if np.all((controls == problem.u_max) | (controls == problem.u_min))
            else "time-optimal control found (bang arcs and the extra structure's arcs)"
        )
    else:
        message = (
            f'verification failed: terminal error {err:.3g} > {problem.terminal_tolerance:g}'
            if not err <= problem.terminal_tolerance
            else 'verification failed: path bound violated'
        )
    if budget_hit:
        message += ' (time budget reached: structure search stopped early)'
    elif shooting is not None and shooting.get('pulse_stopped'):
        message += ' (time budget reached: pulse search stopped early)'
    first = _first_control(problem, controls)
    return BangBangResult(
        success=success,
        message=message,
        x=arcs,
        arcs=arcs,
        t_f=float(arcs.sum()),
        switch_times=traj.switch_times,
        controls=controls,
        first_control=first,
        n_switches=int(arcs.size - 1),
        terminal_state=traj.final_state,
        terminal_error=float(err),
        structures=structures,
        nfev=int(nfev),
        wall_time=time.perf_counter() - started,
        seed=seed,
        problem=problem,
        trajectory=traj,
        options=options,
        shooting=shooting,
    )


def _polish_and_pulses(problem, entry, arcs, controls, options):
    """
    Return ``(arcs, controls, nfev)``: a structure's answer, collapsed, polished, with pulses.

    ``arcs``, ``controls``: ``entry``'s schedule with its zero arcs dropped.  A collapsed
    schedule is polished by SLSQP (kept where it reaches the target no slower); pulses go into it
    (:func:`~.reinsert.reinsert_pulses`) where it collapsed, or always, per
    ``options.reinsert_pulses`` (exact mode, problems without a ``shooting_segment``).
    """
    nfev = 0
    exact = options.sqp_mode == 'exact'
    collapsed = arcs.size < entry['arcs'].size
    if collapsed and exact:
        polished = refine_arcs(problem, controls, arcs, mode='exact', correct=True)
        nfev += polished.nfev
        if reaches_target(problem, polished) and polished.t_f <= entry['t_f'] + 1e-9:
            arcs = polished.x
    if (
        (collapsed or options.reinsert_pulses == 'always')
        and options.reinsert_pulses != 'off'
        and exact
        and problem.shooting_segment is None
    ):
        # a schedule that collapsed is a smaller structure's: its own optimum may hold short
        # pulses the swarm did not land on; so may a neighbour structure's optimum of any
        # answer (a first arc of a few ms that no swarm resolves)
        arcs, controls, more = reinsert_pulses(
            problem,
            arcs,
            controls,
            max_switches=options.max_switches,
            improve_tol=options.improve_tol,
            collapse_tol=options.collapse_tol,
            screen_iterations=options.screen_iterations,
            screen_stall=options.screen_stall,
            cut_stall=options.pulse_cut_stall,
            positions=options.reinsert_positions,
        )
        nfev += more
    return arcs, controls, nfev


def _shooting_polish(problem, arcs, controls, options, deadline=None):
    """
    Polish ``arcs`` by multiple shooting; return (arcs, controls, report).

    The answer is polished as it is and, with ``options.shooting_polish`` "pulse", with one more
    pulse (:func:`~.shooting.insert_pulse`).  A polished schedule replaces the given one only
    where it is faster by more than ``options.improve_tol`` and, once its last arcs are
    corrected on the verification integrator, passes the same check (terminal error and path
    bounds).
    """
    from .shooting import insert_pulse, refine_multiple_shooting

    t_before = float(np.sum(arcs))
    report = {'t_f_before': t_before, 'used': False, 'pulse': False, 'message': '', 'nfev': 0}
    segment = problem.shooting_segment
    candidates = []
    try:
        shot = refine_multiple_shooting(problem, controls, arcs, segment=segment)
        report.update(message=shot.message, t_f_shooting=shot.t_f, nfev=shot.nfev)
        candidates.append((shot, controls, False))
        if options.shooting_polish == 'pulse':
            found = insert_pulse(problem, controls, arcs, segment=segment, deadline=deadline)
            report['nfev'] += found.nfev
            report['pulse_stopped'] = bool(found.stopped)
            if found.success:
                report['t_f_pulse'] = found.t_f
                candidates.append((found, found.controls, True))
    except (ArithmeticError, ValueError) as exc:
        report['message'] = str(exc)
    for shot, trial, pulse in sorted(candidates, key=lambda c: c[0].t_f):
        if not (shot.success and shot.t_f < t_before - options.improve_tol):
            break
        fixed, polished_controls, why = confirm_schedule(
            problem, shot.x, trial, options.collapse_tol, t_before - options.improve_tol
        )
        if fixed is not None:
            report.update(used=True, pulse=pulse)
            return fixed, polished_controls, report
        if 'diverged' not in why:
            report['message'] = why
    return arcs, controls, report


def _failure(problem, reason, structures, nfev, started, seed) -> BangBangResult:
    return BangBangResult(
        success=False,
        message=reason,
        x=np.empty(0),
        arcs=np.empty(0),
        t_f=float('inf'),
        switch_times=np.empty(0),
        controls=np.empty(0),
        first_control=0,
        n_switches=-1,
        terminal_state=np.full(problem.n_states, np.nan),
        terminal_error=float('inf'),
        structures=structures,
        nfev=int(nfev),
        wall_time=time.perf_counter() - started,
        seed=seed,
        problem=problem,
        trajectory=None,
    )
