"""
The solver's settings and its answer: :class:`SolverOptions` and :class:`BangBangResult`.

The defaults are the paper's (swarm 30, c1 = c2 = 2.1, the SQP switch when the best fitness
changes less than 1e-4 over 10 iterations, Steps 1-7 from 4 switches), plus the documented
additions that make the search reliable (the free last arc, the exact penalty, screening,
successive cuts); the result is a :class:`scipy.optimize.OptimizeResult` with the schedule,
its trajectory and the structures tried.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.optimize import OptimizeResult

from .sqp import PENALTY_FORMS, SQP_MODES


__all__ = ['SolverOptions', 'BangBangResult', 'SHOOTING_POLISH', 'REINSERT_PULSES']


#: Values of ``SolverOptions.shooting_polish``.
SHOOTING_POLISH = ('off', 'polish', 'pulse')

#: Values of ``SolverOptions.reinsert_pulses``.
REINSERT_PULSES = ('off', 'collapsed', 'always')


@dataclass(frozen=True)
class SolverOptions:
    """
    Settings of the IPSO-SQP search (defaults: the paper's, plus documented additions).

    Swarm: ``n_particles`` 30, ``c1`` = ``c2`` = 2.1, stop when the best cost
    changes less than ``stall_tol`` over ``stall_iterations`` iterations or at
    ``max_iterations``; ``velocity_clamp`` as a fraction of the bound range.
    SQP: ``sqp_mode`` ``exact`` (terminal equality constraints) or ``penalty``
    (Eq. 13 with ``penalty_weight``).  The paper starts SQP from the swarm's best
    point; here a cheap SLSQP at the swarm's step (``screen_iterations``) first
    runs from up to ``n_screen`` distinct personal bests and the ``n_refine``
    best screened points get the accurate SLSQP; a screening SLSQP whose terminal error,
    still 1000 tolerances off, has not fallen by 10 % in ``screen_stall`` iterations stops
    (a structure that cannot reach the target; 0: run to ``screen_iterations``); where every
    screen of a structure stopped so, the ``rescreen`` closest run on from where they stopped
    under a stall cut three times as patient (a stalled screen is no proof that the structure
    cannot reach the target; 0: none).  The
    swarm scores particles with ``swarm_penalty`` ("norm": exact penalty, default;
    "squared": Eq. 13) and ``swarm_penalty_weight``.  Structure search: start at
    ``initial_switches``, explore down to 0 and up to ``max_switches``, for the
    signs in ``first_signs``; an improvement must beat the best ``t_f`` by
    ``improve_tol`` (s).  Arcs shorter than ``collapse_tol`` (s) are removed from
    the reported answer.  ``time_budget`` (s) stops the search early (None: no limit).
    ``free_last_arc`` (an addition to the paper): the swarm scores each particle
    at the best point along its last arc (the last duration becomes a horizon)
    and moves the particle there, which removes one dimension from the search.
    ``shooting_polish``, for a problem with a ``shooting_segment``: ``"pulse"`` (default)
    polishes the answer by multiple shooting and also tries it with one more pulse
    (:func:`~.shooting.insert_pulse`; seconds), ``"polish"`` only the former, ``"off"`` none.
    ``threads``: the structures of a wave of the structure search run on this many threads, and
    a structure searched alone splits its swarm's integrations over them (the same answer for
    any count; 1 where processes already share the cores, as in a campaign).
    ``parallel_starts``: the first wave holds every first sign's start structure, all searched
    without a cut, instead of one structure (after the extra structures, which come first either
    way); for searches without successive cuts (``n_cuts`` 0), where a search without a cut costs
    about what one under a cut does.  ``screen_incumbent``: a structure searched under the cut
    of another's schedule also screens from that schedule wherever it is this structure's with
    zero arcs added (:func:`embed_schedule`): a better schedule just off it (a short pulse, a
    narrow basin the swarm's particles may miss) is then found without a long swarm.
    ``reinsert_pulses``: ``"always"`` (default; True means the same), pulses of the other
    level are put into the answer at ``reinsert_positions`` instants inside each arc and at its
    ends, and polished (:func:`~.reinsert.reinsert_pulses`; problems without a
    ``shooting_segment``); ``"collapsed"``, only where the winner collapsed to fewer arcs (a
    smaller structure's schedule); ``"off"`` (or False), never.  With ``"always"`` the
    ``reinsert_runners_up`` fastest other answers within ``runner_up_gap`` (a fraction) of the
    best get the pulses too (the best of all kept).
    ``pulse_cut_stall``: a screen of the pulse search whose final time has sat at or above the
    answer's for that many iterations in a row stops (its pulse has closed up onto the answer it
    came from, a point SLSQP can circle to its iteration limit; 0: never).
    ``collapse_screens``: where a structure's swarm ends on a one-arc near miss (the start flown
    at one level to its closest point: the particles found no basin), that many more screens
    start from a fresh spread of arc vectors, even in the total time (0: none).
    ``revisit_gap``: once the structure search has ended, every structure whose last search ran
    under a cut (or ended at a time) more than this fraction above the best final time, or ran
    without a cut and found nothing, is searched again under the best's cut, up to
    ``revisit_rounds`` times while the best improves
    (exact mode): a search under a loose cut spreads its swarm over a simplex mostly slower
    than the best, thin where a narrow faster basin lies (0 rounds: none).
    """

    n_particles: int = 30
    c1: float = 2.1
    c2: float = 2.1
    max_iterations: int = 200
    stall_tol: float = 1e-4
    stall_iterations: int = 10
    velocity_clamp: float = 0.2
    penalty_weight: float = 1e3
    swarm_penalty: str = 'norm'
    swarm_penalty_weight: float = 10.0
    sqp_mode: str = 'exact'
    n_refine: int = 2
    n_screen: int = 30
    screen_iterations: int = 40
    screen_stall: int = 5
    rescreen: int = 2
    initial_switches: int = 4
    max_switches: int = 8
    first_signs: tuple = (1, -1)
    improve_tol: float = 1e-6
    collapse_tol: float = 1e-5
    free_last_arc: bool = True
    n_cuts: int = 2
    cut_fraction: float = 1e-3
    time_budget: Optional[float] = None
    shooting_polish: str = 'pulse'
    threads: int = 1
    parallel_starts: bool = False
    screen_incumbent: bool = False
    reinsert_pulses: str = 'always'
    reinsert_positions: int = 9
    reinsert_runners_up: int = 1
    runner_up_gap: float = 0.05
    pulse_cut_stall: int = 12
    collapse_screens: int = 30
    revisit_gap: float = 0.01
    revisit_rounds: int = 2

    def __post_init__(self):
        if isinstance(self.reinsert_pulses, (bool, np.bool_)):  # the on/off of earlier releases
            mode = 'always' if self.reinsert_pulses else 'off'
            object.__setattr__(self, 'reinsert_pulses', mode)
        checks = [
            (self.n_particles >= 2, 'n_particles must be >= 2'),
            (self.c1 >= 0 and self.c2 >= 0, 'c1 and c2 must be >= 0'),
            (self.max_iterations >= 1, 'max_iterations must be >= 1'),
            (self.stall_iterations >= 1, 'stall_iterations must be >= 1'),
            (self.stall_tol >= 0, 'stall_tol must be >= 0'),
            (self.velocity_clamp > 0, 'velocity_clamp must be > 0'),
            (
                self.penalty_weight > 0 and self.swarm_penalty_weight > 0,
                'penalty weights must be > 0',
            ),
            (self.swarm_penalty in PENALTY_FORMS, f'swarm_penalty must be one of {PENALTY_FORMS}'),
            (self.sqp_mode in SQP_MODES, f'sqp_mode must be one of {SQP_MODES}'),
            (
                self.n_refine >= 1 and self.n_screen >= 1 and self.screen_iterations >= 1,
                'n_refine, n_screen and screen_iterations must be >= 1',
            ),
            (self.screen_stall >= 0, 'screen_stall must be >= 0'),
            (self.rescreen >= 0, 'rescreen must be >= 0'),
            (
                self.reinsert_pulses in REINSERT_PULSES,
                f'reinsert_pulses must be one of {REINSERT_PULSES} (or True, False)',
            ),
            (
                min(
                    self.reinsert_positions,
                    self.reinsert_runners_up,
                    self.collapse_screens,
                    self.pulse_cut_stall,
                )
                >= 0,
                'reinsert_positions, reinsert_runners_up, collapse_screens and pulse_cut_stall '
                'must be >= 0',
            ),
            (
                self.revisit_gap > 0 and self.revisit_rounds >= 0 and self.runner_up_gap >= 0,
                'revisit_gap must be > 0, revisit_rounds >= 0 and runner_up_gap >= 0',
            ),
            (
                0 <= self.initial_switches <= self.max_switches,
                'initial_switches must be in [0, max_switches]',
            ),
            (
                len(self.first_signs) >= 1 and all(s in (1, -1) for s in self.first_signs),
                'first_signs must hold +1 and/or -1',
            ),
            (self.collapse_tol >= 0 and self.improve_tol >= 0, 'tolerances must be >= 0'),
            (
                self.n_cuts >= 0 and 0 < self.cut_fraction < 1,
                'n_cuts >= 0 and 0 < cut_fraction < 1',
            ),
            (self.time_budget is None or self.time_budget > 0, 'time_budget must be > 0'),
            (
                int(self.threads) == self.threads and 1 <= self.threads <= 64,
                'threads must be a whole number in [1, 64]',
            ),
            (
                self.shooting_polish in SHOOTING_POLISH,
                f'shooting_polish must be one of {SHOOTING_POLISH}',
            ),
        ]
        for ok, message in checks:
            if not ok:
                raise ValueError(f'solver options: {message}')


class BangBangResult(OptimizeResult):
    """
    Answer of :func:`solve_bangbang`.

    Fields: ``success``, ``message``, ``x`` (= ``arcs``, s), ``t_f`` (s),
    ``arcs``, ``switch_times`` (s), ``controls`` (level of each arc, or the value of an
    extra structure's arc), ``first_control`` (+1/-1, 0 when the first arc is at neither
    level), ``n_switches``, ``terminal_state``,
    ``terminal_error`` (Euclidean, constrained components, by the adaptive
    DOP853 integrator), ``structures`` (list of dicts, one per structure tried),
    ``nfev`` (trajectory integrations), ``wall_time`` (s), ``seed``, ``problem``,
    ``shooting`` (None, or the multiple-shooting polish's report: ``t_f_before``,
    ``t_f_shooting``, ``t_f_pulse``, ``used``, ``pulse``, ``pulse_stopped`` (the time budget
    ended the pulse search), ``nfev``, ``message``; see
    ``BangBangProblem.shooting_segment``).
    ``sample(t)`` gives states at times ``t``; ``control_at(t)`` the control (the one held
    from ``t`` on at a switch); ``sample_times()`` a grid with every switch instant on it.
    """

    def sample(self, t) -> np.ndarray:
        return self.trajectory.sample(t)

    def control_at(self, t) -> np.ndarray:
        return self.trajectory.control_at(t)

    def time_grid(self, n: int = 400) -> np.ndarray:
        return np.linspace(0.0, self.t_f, n)

    def sample_times(self, max_step: float = 0.01) -> np.ndarray:
        """Return times over [0, t_f] at most ``max_step`` s apart, every switch among them."""
        if not max_step > 0:
            raise ValueError(f'max_step must be > 0 s, got {max_step}')
        grid = np.linspace(0.0, self.t_f, int(np.ceil(self.t_f / max_step)) + 1)
        return np.unique(np.concatenate([grid, self.switch_times]))

    def to_dict(self) -> dict:
        """JSON-ready summary (plain floats and lists)."""

        def num(v):
            return None if v is None or not np.isfinite(v) else float(v)

        return {
            'problem': self.problem.name,
            'success': bool(self.success),
            'message': self.message,
            't_f': num(self.t_f),
            'arcs': [float(a) for a in self.arcs],
            'switch_times': [float(t) for t in self.switch_times],
            'controls': [float(u) for u in self.controls],
            'first_control': int(self.first_control),
            'n_switches': int(self.n_switches),
            'terminal_state': [float(v) for v in self.terminal_state],
            'terminal_error': num(self.terminal_error),
            'nfev': int(self.nfev),
            'wall_time': float(self.wall_time),
            'seed': self.seed,
            'shooting': (
                None
                if self.get('shooting') is None
                else {k: (num(v) if isinstance(v, float) else v) for k, v in self.shooting.items()}
            ),
            'structures': [
                {k: (num(v) if isinstance(v, float) else v) for k, v in s.items()}
                for s in self.structures
            ],
        }
