"""
Surfacing plans computed in a worker process (no rclpy).

A node's executor threads and the solver would share one interpreter lock: with odometry
arriving at a few hundred messages a second the solve slowed down 20-70 times in measurements.
:class:`PlanWorker` runs :func:`solve_surfacing` in a separate process instead, with the model
compiled once per process, so the node keeps serving at full speed and the solve does too.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field, replace
import multiprocessing
import signal
import time
from typing import Optional

import numpy as np

from .kalman import constant_sensitivities, MAX_CONSTANT_CHANGE, perturbed_models
from ..signals import blocked_interrupts


__all__ = [
    'PLANNER_SEARCH',
    'SurfacingRequest',
    'ReplanRequest',
    'solve_surfacing',
    'solve_replan',
    'plan_data',
    'with_estimate',
    'with_filter_estimate',
    'attribute_disturbance',
    'PlanWorker',
]


def _planner_search() -> dict:
    from ..vehicle.surfacing import SURFACING_SEARCH

    return dict(
        n_particles=30,
        c1=2.1,
        c2=2.1,
        max_iterations=200,
        stall_tol=1e-4,
        # with the screening of the incumbent (SURFACING_SEARCH), 4 iterations find every
        # optimum 10 do (surfacing from 15-80 m, from states along the plans, on perturbed
        # vehicles), in half the integrations
        stall_iterations=4,
        **SURFACING_SEARCH,
        time_budget=30.0,
    )


#: planner_node's default solver options (SolverOptions fields): the paper's swarm, the
#: surfacing structure search, a 30 s budget.  The offline mission loop plans with the same.
PLANNER_SEARCH = _planner_search()


@dataclass(frozen=True)
class SurfacingRequest:
    """Everything a worker needs to plan (plain data, picklable).  Units: SI, radians."""

    model: str
    constants: tuple  # constant entries on top of the named model (AUVModel.with_constants)
    fin_limit: float
    start: tuple  # [u, w, q, theta, x, z]
    pitch_deg: float
    target_depth: float = 0.0
    arc_lower: float = 1e-6
    arc_upper: Optional[float] = None
    tolerance: Optional[float] = None
    options: dict = field(default_factory=dict)  # SolverOptions fields
    current: tuple = (0.0, 0.0)  # water current [north, down] m/s the plan assumes
    disturbance: tuple = (0.0, 0.0, 0.0)  # accelerations [u', w', q'] the plan assumes (SI)
    seed: int = 0
    spacing: float = 0.1  # s between returned samples
    max_pitch_deg: Optional[float] = None  # |pitch| bound along the plan (None: none)
    hold_bandwidth: float = 0.0  # rad/s of a hold arc's pitch law (0: the model's own)


@dataclass(frozen=True)
class ReplanRequest:
    """
    A replan of the plan in force (plain data, picklable).

    ``base`` is the request with the new start (the measured state), the target and the
    fallback search; ``arcs`` (s) and ``controls`` (rad) the plan in force, begun ``elapsed`` s
    before the measurement; ``final_arc_margin`` and ``pitch_relax_deg`` as in
    :func:`~auv_bangbang.guidance.replanning.replan_surfacing`.
    """

    base: SurfacingRequest
    arcs: tuple
    controls: tuple
    elapsed: float
    final_arc_margin: float = 0.0  # rad inside the fin limit on the last arc
    pitch_relax_deg: float = 0.0  # deg the aim may move when the target pitch is out of reach
    global_search: bool = False  # also run the global search and keep the faster plan
    switch_lead: float = 0.0  # standard deviations the first switch is advanced by
    lead_constants: tuple = ()  # (names, covariance rows) of the estimated constants
    lookahead: float = 0.0  # s of the plan in force flown before the replan takes over


def with_estimate(request: SurfacingRequest, estimate, current=None) -> SurfacingRequest:
    """
    Return ``request`` planned on what an estimator found.

    ``estimate`` is a disturbance [u', w', q']
    (:class:`~auv_bangbang.guidance.observers.DisturbanceEstimator`), constant factors ``{name:
    factor}`` (:class:`~auv_bangbang.guidance.observers.ConstantsEstimator`, appended to the
    request's constant entries) or None (the request as it is); ``current`` (north, down) m/s, the
    water current estimated (:attr:`~auv_bangbang.guidance.kalman.StateFilter.current`), or None.
    """
    if current is not None:
        request = replace(request, current=tuple(float(v) for v in current))
    if estimate is None:
        return request
    if isinstance(estimate, dict):
        entries = tuple(f'{name}*{factor!r}' for name, factor in estimate.items())
        return replace(request, constants=tuple(request.constants) + entries)
    return replace(request, disturbance=tuple(float(v) for v in estimate))


_MODELS: dict = {}


def request_model(request: SurfacingRequest):
    """Return the model a request plans on (its constants, fin limit, current, disturbance)."""
    return _model(request)


def _model(request: SurfacingRequest):
    from ..vehicle.models import make_model

    key = (
        request.model,
        tuple(request.constants),
        request.fin_limit,
        tuple(request.current),
        tuple(request.disturbance),
        request.hold_bandwidth,
    )
    if key not in _MODELS:
        model = make_model(request.model, fin_limit=request.fin_limit).with_constants(
            request.constants
        )
        if any(request.current) or any(request.disturbance):
            model = replace(
                model, current=request.current, disturbance=request.disturbance, dynamics=None
            )
        if request.hold_bandwidth > 0.0:
            model = replace(model, hold_bandwidth=request.hold_bandwidth, dynamics=None)
        while len(_MODELS) >= 16:  # replans on estimated models: keep the latest few
            _MODELS.pop(next(iter(_MODELS)))
        _MODELS[key] = model
    return _MODELS[key]


def solve_surfacing(request: SurfacingRequest) -> dict:
    """
    Plan one request.

    Plan one request; returns plain data (``success``, ``message``, ``t_f``, ``arcs``,
    ``controls``, ``switch_times``, ``fin_times``, ``fins``, ``terminal_error``,
    ``structures``, ``nfev``, ``times``, ``states`` sampled every ``spacing`` s plus t_f,
    ``wall_time``; see :func:`plan_data`).
    """
    from ..solver.integrate import DivergenceError
    from ..solver.search import solve_bangbang, SolverOptions
    from ..vehicle.surfacing import simulate_schedule, surfacing_problem

    started = time.perf_counter()
    model = _model(request)
    start = np.asarray(request.start, dtype=float)
    out = {'success': False, 'message': '', 'structures': 0, 'nfev': 0, 't_f': float('inf')}
    try:
        problem = surfacing_problem(
            model,
            start=start,
            pitch_deg=request.pitch_deg,
            target_depth=request.target_depth,
            arc_lower=request.arc_lower,
            arc_upper=request.arc_upper,
            tolerance=request.tolerance,
            max_pitch_deg=request.max_pitch_deg,
        )
    except ValueError as exc:
        out.update(message=str(exc), wall_time=time.perf_counter() - started)
        return out
    try:  # a model that diverges from this start cannot be planned: say so at once
        simulate_schedule(model, [min(2.0, problem.arc_bounds[1])], [0.0], start=start)
    except DivergenceError as exc:
        out.update(
            message=f'the model diverges from this start: {exc}',
            wall_time=time.perf_counter() - started,
        )
        return out
    result = solve_bangbang(problem, options=SolverOptions(**request.options), seed=request.seed)
    out.update(
        success=bool(result.success),
        message=result.message,
        structures=len(result.structures),
        nfev=int(result.nfev),
        wall_time=time.perf_counter() - started,
    )
    if result.success:
        out.update(plan_data(result, request.spacing, model))
    return out


def plan_data(result, spacing: float, model) -> dict:
    """
    Return the schedule of a solved plan and its samples every ``spacing`` s plus t_f.

    ``controls`` are the arcs' control values (a hold arc's code among them); ``fin_times``
    and ``fins`` (s, rad) the fins as steps, a hold arc's as dense steps
    (:func:`~auv_bangbang.vehicle.surfacing.fin_schedule`): what a fin schedule carries.
    """
    from ..vehicle.surfacing import fin_schedule

    times = np.append(np.arange(0.0, result.t_f, spacing), result.t_f)
    fin_times, fins = fin_schedule(model.dynamics, result.trajectory, result.controls)
    return {
        'fin_times': fin_times.tolist(),
        'fins': fins.tolist(),
        't_f': float(result.t_f),
        'arcs': np.asarray(result.arcs).tolist(),
        'controls': np.asarray(result.controls).tolist(),
        'switch_times': np.asarray(result.switch_times).tolist(),
        'terminal_error': float(result.terminal_error),
        'times': times.tolist(),
        'states': result.trajectory.sample(times).tolist(),
    }


def solve_replan(request: ReplanRequest) -> dict:
    """
    Replan the plan in force from the measured state.

    Calls :func:`~auv_bangbang.guidance.replanning.replan_surfacing` (warm start, the request's
    search as fallback) on the request's model; returns the plain data of :func:`solve_surfacing`
    plus ``method`` (warm, global, relaxed, lead, none), ``pitch_deg`` (the arrival pitch aimed
    at) and ``warm_message``.  With ``global_search`` a warm answer is raced against the global
    search from the same start, the faster kept; with ``switch_lead`` a plan that begins with a
    nose-up arc and then switches nose-down is planned again on the model whose switch comes
    that many standard deviations earlier
    (:func:`~auv_bangbang.guidance.switch_lead.switch_lead_request`).  With ``lookahead`` all
    of this starts from the state the plan in force reaches that many seconds on, and the answer
    begins with that stretch of it (:mod:`~auv_bangbang.guidance.lookahead`; ``lookahead`` in
    the answer, s).
    """
    from .lookahead import ahead_request, with_prefix

    ahead, prefix = ahead_request(request)
    return with_prefix(_solve_ahead(ahead), prefix, request)


def _solve_ahead(request: ReplanRequest) -> dict:
    out = _solve_replan(request)
    if request.global_search and out['success'] and out['method'] != 'global':
        found = solve_surfacing(request.base)
        gain = LEVEL_GAIN if _leveled(out, request.base.fin_limit) else GLOBAL_GAIN
        if found['success'] and found['t_f'] < out['t_f'] - gain:
            out = dict(
                found,
                method='global',
                pitch_deg=request.base.pitch_deg,
                warm_message=f'global search {out["t_f"] - found["t_f"]:.3g} s faster',
            )
    if request.switch_lead > 0 and out['success']:
        from .switch_lead import switch_lead_request

        led = switch_lead_request(request, out)
        if led is not None:
            again = _solve_replan(led, fallback=False)
            if again['success']:
                out = dict(again, method='lead')
    return out


#: How much faster (s) the global search's plan must be than a warm replan to replace it: on
#: the nominal paper vehicle a plan 0.04 s faster that switches at once leaves the next replan
#: a lone last arc, which meets no two terminal conditions; a fin switched 1 s early costs 0.7 s.
GLOBAL_GAIN = 0.1

#: How much faster (s) the global search's plan must be than a warm replan that flies one arc
#: below the fin limit (a lone last arc's level moved,
#: :func:`~auv_bangbang.guidance.replanning.final_arc_level`).  The global search's plan holds
#: the whole fin and meets the target with a nose-up pulse: planned on an estimate, the pulse
#: spends at once the fin a level keeps in reserve for the next replans.  On the paper's 200
#: drawn vehicles (seed 0, default noise, offline) 83.4 % of those that reach the band
#: succeed, against 80.6 % when every lone arc holds the whole fin and adds a pulse, with 52
#: deg of fin travel a mission against 66 (median); with 0.1 s, 81.7 % (on draws 0-49, 36 of
#: 43 with 0.1 s or 0.3 s, 35 with 0.6 s).
LEVEL_GAIN = 0.3


def _leveled(plan: dict, fin_limit: float) -> bool:
    """Return whether ``plan`` is one bang arc below the fin limit (a level moved)."""
    controls = plan['controls']
    return len(controls) == 1 and 0 < abs(controls[0]) < fin_limit - 1e-9


def _solve_replan(request: ReplanRequest, fallback: bool = True) -> dict:
    from .replanning import replan_surfacing

    base = request.base
    result = replan_surfacing(
        _model(base),
        np.asarray(base.start, dtype=float),
        np.asarray(request.arcs, dtype=float),
        np.asarray(request.controls, dtype=float),
        float(request.elapsed),
        pitch_deg=base.pitch_deg,
        target_depth=base.target_depth,
        tolerance=base.tolerance,
        fallback_options=base.options if fallback else None,
        seed=base.seed,
        final_arc_margin=request.final_arc_margin,
        max_pitch_deg=base.max_pitch_deg,
        pitch_relax_deg=request.pitch_relax_deg,
        arc_upper=base.arc_upper,
    )
    out = {
        'success': bool(result.success),
        'message': result.message,
        'method': result.method,
        'pitch_deg': result.pitch_deg,
        'warm_message': result.warm_message,
        'structures': 0,
        'nfev': int(result.nfev),
        't_f': float('inf'),
        'wall_time': result.wall_time,
    }
    if result.success:
        out.update(plan_data(result, base.spacing, _model(base)))
    return out


def _ignore_interrupts():
    """Ctrl-C reaches the whole process group: the node shuts its worker down itself."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class PlanWorker:
    """
    One solver process: :meth:`submit` returns a Future at once, :meth:`solve` blocks.

    The solve runs in the worker, so the caller keeps its interpreter lock.
    """

    def __init__(self):
        self._pool = None
        self._running = None  # the Future of the latest submitted job
        self._warming = None
        self._start()

    def _start(self):
        # spawn: never fork a process that runs DDS threads
        self._pool = ProcessPoolExecutor(
            max_workers=1,
            mp_context=multiprocessing.get_context('spawn'),
            initializer=_ignore_interrupts,
        )

    def warm_up(self, request: SurfacingRequest):
        """
        Start the worker and load its kernels with a tiny solve; return its Future at once.

        Requests solved meanwhile wait behind it in the worker (one process, first come).
        """
        tiny = {
            'max_iterations': 1,
            'n_screen': 1,
            'n_cuts': 0,
            'initial_switches': 1,
            'max_switches': 1,
            'first_signs': (1,),
            'n_particles': 2,
        }
        self._warming = self._submit(SurfacingRequest(**{**asdict(request), 'options': tiny}))
        return self._warming

    def _submit(self, request):
        # a Ctrl-C reaches the whole process group: the worker (started by the first submit) is
        # born with SIGINT blocked (the mask is inherited through exec), so it cannot die in its
        # own start-up; the node's handlers are untouched, a SIGINT meanwhile is only delayed
        with blocked_interrupts():
            job = solve_replan if isinstance(request, ReplanRequest) else solve_surfacing
            return self._pool.submit(job, request)

    def submit(self, request):
        """
        Start solving a SurfacingRequest or a ReplanRequest; return its Future at once.

        Jobs run one at a time, in order.  A job that fails or is given up on needs
        :meth:`restart`.
        """
        self._running = self._submit(request)
        return self._running

    def restart(self):
        """Kill the worker (a job that hung or broke it) and start a fresh one."""
        self.shutdown(force=True)
        self._start()

    def solve(self, request, timeout: float) -> dict:
        """
        Solve a SurfacingRequest or a ReplanRequest in the worker; block for the answer.

        On a timeout or a dead worker: a fresh worker and RuntimeError.
        """
        future = self.submit(request)
        try:
            return future.result(timeout=timeout)
        except Exception as exc:  # noqa: BLE001 - timeout, broken pool, pickling: restart, report
            self.restart()
            raise RuntimeError(f'solver worker failed: {exc!r}') from None

    def shutdown(self, force: bool = False):
        """Stop the worker: at once when ``force`` or a solve is running, else cleanly."""
        if self._pool is None:
            return
        busy = any(f is not None and not f.done() for f in (self._running, self._warming))
        if force or busy:
            for process in list(getattr(self._pool, '_processes', {}).values()):
                if process.is_alive():
                    process.kill()
        self._pool.shutdown(wait=True, cancel_futures=True)
        self._pool = None


_SENSITIVITIES: dict = {}


def _constant_sensitivities(request: SurfacingRequest):
    """Return (names, model, perturbed models): the uncertain constants, each a little larger."""
    key = (request.model, tuple(request.constants), request.fin_limit)
    if key not in _SENSITIVITIES:
        plain = replace(request, current=(0.0, 0.0), disturbance=(0.0, 0.0, 0.0))
        model = _model(plain)
        names = model.uncertain_constants()
        while len(_SENSITIVITIES) >= 4:
            _SENSITIVITIES.pop(next(iter(_SENSITIVITIES)))
        _SENSITIVITIES[key] = (names, model, perturbed_models(model, names))
    return _SENSITIVITIES[key]


def attribute_disturbance(request: SurfacingRequest, state, fin: float) -> SurfacingRequest:
    """
    Return ``request`` with its disturbance explained by changes of the uncertain constants.

    A filter sees the model's error as one disturbance [u', w', q'] (SI) at the state it flies
    (``state`` [u, w, q, theta, x, z], ``fin`` rad); planned as a constant acceleration it
    keeps its sign when the fin changes, where the part due to the fin's own coefficients
    flips.  Here it is split over the model's uncertain constants
    (:meth:`~auv_bangbang.vehicle.models.AUVModel.uncertain_constants`): the smallest relative
    changes (least squares, each at most
    :data:`~auv_bangbang.guidance.kalman.MAX_CONSTANT_CHANGE`) whose model has that
    error at ``state`` and ``fin`` (the Bayesian estimate when every constant is equally
    uncertain and the disturbance known).  They are appended to the request's constants;
    what they leave unexplained stays its disturbance.
    """
    d = np.asarray(request.disturbance, dtype=float)
    x = np.asarray(state, dtype=float)[:6]
    if not (np.any(d) and np.all(np.isfinite(d)) and np.all(np.isfinite(x)) and np.isfinite(fin)):
        return request
    names, model, perturbed = _constant_sensitivities(request)
    jacobian = constant_sensitivities(model, perturbed, x, fin)  # (3, constants)
    if not np.all(np.isfinite(jacobian)) or not np.any(jacobian):
        return request
    change = np.linalg.lstsq(jacobian, d, rcond=None)[0]
    change = np.clip(change, -MAX_CONSTANT_CHANGE, MAX_CONSTANT_CHANGE)
    residual = d - jacobian @ change
    entries = tuple(
        f'{name}*{1.0 + float(c)!r}' for name, c in zip(names, change) if float(c) != 0.0
    )
    return replace(
        request,
        constants=tuple(request.constants) + entries,
        disturbance=tuple(float(v) for v in residual),
    )


def with_filter_estimate(request: SurfacingRequest, state_filter, attribute: bool = True):
    """
    Return ``request`` planned on what an offset-free filter estimated.

    The disturbance and the water current of ``state_filter``
    (:meth:`~auv_bangbang.guidance.kalman.StateFilter.offsets`), and the constants it estimates
    (:meth:`~auv_bangbang.guidance.kalman.StateFilter.estimated_constants`); a filter that
    estimates none, with ``attribute``, has its disturbance explained by the uncertain constants at
    its state and fin (:func:`attribute_disturbance`).
    """
    request = with_estimate(request, *state_filter.offsets())
    if state_filter.n_constants:
        estimated = state_filter.estimated_constants()
        return replace(request, constants=tuple(request.constants) + estimated)
    if attribute and state_filter.x is not None:
        request = attribute_disturbance(request, state_filter.x[:6], state_filter.fin)
    return request
