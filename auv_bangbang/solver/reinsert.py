"""
Pulses re-inserted into a collapsed answer: the search for a structure goes on past a collapse.

A structure's swarm and SLSQP can end on a schedule whose extra arcs have shrunk to nothing: the
answer of a smaller structure, a local optimum, while the structure's own optimum has short
pulses elsewhere (F8 from 20 deg of angle of attack: the 2-switch schedule at 3.51878 s, the
5-switch optimum at 3.49964 s with a first arc of 2 ms and a pulse of 53 ms inside the long
arc).  :func:`reinsert_pulses` puts a short pulse of the other level back into the collapsed
schedule, at every arc's start and at a few instants inside it, screens all the candidates at
the swarm's step in one lockstep batch (:func:`~.screening.screen_arcs`), refines the fastest
few at the accurate step and keeps the best that reaches the target, round after round while it
improves; a candidate is kept only once the adaptive integrator of the verification confirms it.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

from .screening import screen_arcs
from .sqp import refine_arcs
from .structure import collapse_arcs, confirm_schedule, reaches_target


__all__ = ['reinsert_pulses', 'pulse_candidates']


def pulse_candidates(problem, arcs, controls, pulse: float, positions: int, max_arcs: int):
    """
    Return the schedules with one pulse more: a list of (arcs s, controls).

    Into each bang arc, a pulse of the other level lasting ``pulse`` s (at most a third of the
    arc) goes at its start, at ``positions`` instants spread inside it, and at its end; a
    schedule that would have more than ``max_arcs`` arcs (after merging equal neighbours) is
    left out.  Arcs of another control (a hold arc) get no pulse.
    """
    arcs = np.asarray(arcs, dtype=float)
    controls = np.asarray(controls, dtype=float)
    levels = (problem.u_min, problem.u_max)
    found = []
    for k, (length, u) in enumerate(zip(arcs, controls)):
        if u not in levels:
            continue
        other = levels[0] if u == levels[1] else levels[1]
        width = min(pulse, length / 3.0)
        after = k + 1
        for tau in np.linspace(0.0, length - width, positions + 2):
            pieces = np.array([tau, width, length - tau - width])
            trial = np.concatenate([arcs[:k], pieces, arcs[after:]])
            levels_k = np.concatenate([controls[:k], [u, other, u], controls[after:]])
            keep = trial > 0.0
            merged_arcs, merged_controls = collapse_arcs(trial[keep], levels_k[keep], 0.0)
            if merged_arcs.size <= max_arcs and merged_arcs.size > arcs.size:
                found.append((merged_arcs, merged_controls))
    return found


def reinsert_pulses(
    problem,
    arcs,
    controls,
    *,
    max_switches: int,
    improve_tol: float,
    collapse_tol: float,
    screen_iterations: int = 40,
    screen_stall: int = 5,
    cut_stall: int = 12,
    positions: int = 6,
    pulse: Optional[float] = None,
    n_refine: int = 2,
    rounds: int = 3,
) -> tuple:
    """
    Return (arcs, controls, nfev): ``arcs`` improved by re-inserted pulses, or as given.

    ``pulse`` (s; default 1 % of the schedule's duration); each round screens the candidates of
    :func:`pulse_candidates` (up to ``max_switches`` + 1 arcs; a screen whose final time has sat
    on the schedule's own for ``cut_stall`` iterations in a row stops there: its pulse has
    closed up, 0: never), refines the ``n_refine``
    fastest screened ones that reach the target within 1000 tolerances, moves their last arcs onto
    the verification trajectory's target (:func:`~.shooting.correct_final_arcs`) and keeps the
    fastest that passes the verification (:func:`~.structure.verify_arcs`) faster by more than
    ``improve_tol``; the next round starts from it.
    """
    arcs = np.asarray(arcs, dtype=float)
    controls = np.asarray(controls, dtype=float)
    t_best = float(np.sum(arcs))
    width = 0.01 * t_best if pulse is None else float(pulse)
    nfev = 0
    for _ in range(rounds):
        candidates = pulse_candidates(problem, arcs, controls, width, positions, max_switches + 1)
        groups: dict = {}  # screened in lockstep, one structure a batch
        for trial_arcs, trial_controls in candidates:
            groups.setdefault(trial_controls.tobytes(), (trial_controls, []))[1].append(trial_arcs)
        screened = []
        for trial_controls, starts in groups.values():
            answers = screen_arcs(
                problem,
                trial_controls,
                starts,
                problem.swarm_step,
                max_iterations=screen_iterations,
                t_max=t_best,
                stall_iterations=screen_stall,
                stall_above=1e3 * problem.terminal_tolerance,
                stall_at_cut=cut_stall,
            )
            nfev += sum(r.nfev for r in answers)
            screened += [
                (r.t_f, r.x, trial_controls)
                for r in answers
                if np.isfinite(r.t_f)
                and r.terminal_error <= 1e3 * problem.terminal_tolerance
                and r.violation <= 1e-10
                and r.t_f < t_best - improve_tol
            ]
        screened.sort(key=lambda c: c[0])
        better = None
        for _, start, trial_controls in screened[:n_refine]:
            refined = refine_arcs(problem, trial_controls, start, mode='exact', correct=True)
            nfev += refined.nfev
            if not (reaches_target(problem, refined) and refined.t_f < t_best - improve_tol):
                continue
            # a short pulse is where the RK4 of the refinement and the adaptive verification
            # differ most: the last arcs are moved onto the verification's target first
            fixed, kept_controls, _ = confirm_schedule(
                problem, refined.x, trial_controls, collapse_tol, t_best - improve_tol
            )
            nfev += 1
            if fixed is not None and (better is None or float(np.sum(fixed)) < better[0]):
                better = (float(np.sum(fixed)), fixed, kept_controls)
        if better is None:
            break
        t_best, arcs, controls = better
    return arcs, controls, nfev
