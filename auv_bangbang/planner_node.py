"""
``planner_node``: serves time-optimal surfacing plans computed by IPSO-SQP.

* service ``auv/plan_surfacing`` (``nav_msgs/srv/GetPlan``):
  - ``start``: an empty ``header.frame_id`` plans from the latest ``auv/odom`` (the live state,
    velocities included; the plan is stamped with that odometry's time); otherwise the pose
    (frame ``world_frame``) gives x, depth and pitch, at the start speed, w = q = 0, stamped now.
  - ``goal``: an empty ``header.frame_id`` means the configured nest (``target_depth``,
    ``target_pitch_deg``); otherwise its depth (z) and pitch are the target.
  - ``tolerance``: the allowed terminal error (m, rad); 0 means the model's default.
  - response: the planned ``nav_msgs/Path``, one pose every ``path_spacing`` s and one at t_f,
    each stamped at plan start + t.  An empty path means failure; the reason is logged and
    published on ``/diagnostics``.
* latched (transient local, depth 1): ``auv/plan/path`` and ``auv/plan/fin_schedule``
  (``trajectory_msgs/JointTrajectory``, joint ``stern_plane``, one point at the start and at
  every switch; a hold arc as a point every 0.02 s).  ``max_pitch_deg`` bounds |pitch| along
  the plan (default -1, the model's: 30 deg on remus100, none on paper;
  :func:`~auv_bangbang.auv_models.max_pitch_for`).  A failed request leaves the last good plan
  in place.
* ``/diagnostics`` after every request: outcome or reason, t_f, switch times, terminal error,
  structures tried, solve wall time, seed, the pitch bound planned (``max_pitch_deg``, 0: none).
* receding horizon (``replan_period`` > 0; 0, the default, is the paper's plan-once scheme): a
  plan asked for from the live state becomes the plan in force.  Every ``replan_period`` s of
  mission time (odometry stamps) it is replanned from the latest odometry, warm-started from the
  plan in force with the request's target (:func:`~auv_bangbang.replanning.replan_surfacing`,
  the configured search as fallback, its budget cut to the period), until ``replan_freeze`` s
  before the planned surfacing or the surface.  A new plan is published on the latched topics,
  stamped with its odometry's time; a failed replan keeps the plan in force and says why.
  Each replan is reported on
  ``/diagnostics`` (status ``planner_node receding horizon``: method, solve time, t_f, how far
  the planned surfacing moved).  A plan from a given pose is a what-if: it ends replanning.
  Service requests and replans are served one at a time, each live plan from a newer odometry
  than the last plan's (a request waits up to 1 s for one; a paused clock repeats its stamp),
  so plan stamps strictly increase.
  A restarted planner has no plan in force until it is asked for one again.
  When no schedule reaches the target pitch, ``replan_pitch_relax_deg`` > 0 lets a replan aim
  at the nearest pitch it can reach (up to that far off; the diagnostics say so) instead of
  keeping a plan in force that misses by more; the next replan aims at the target again.
  Replans plan the last arc ``final_arc_margin_deg`` inside the fin limit (the arrival pitch is
  decided there, and a saturated fin leaves the PID nothing to correct with);
  ``plan_fin_margin_deg`` plans every arc of every plan that far inside it.
  With ``disturbance_observer`` replans plan on the model plus the disturbance accelerations
  [u', w', q'] a :class:`~auv_bangbang.estimation.DisturbanceEstimator` sees in the last
  ``observer_window`` s of odometry, each paired by stamp with the fin held up to it: the fin
  feedback on ``auv/joint_states`` (``sensor_msgs/JointState``, joint ``fin_joint``, stamped
  with the end of the interval it was held over; ``sim_node`` publishes it), or with
  ``observer_fin_source`` ``fin_cmd`` for a vehicle without one, the latest ``auv/fin_cmd`` on
  each odometry's arrival (a command that crosses an odometry in transport is then mispaired);
  the estimate is in each replan's diagnostics.  With ``constants_estimator`` instead, a
  :class:`~auv_bangbang.estimation.ConstantsEstimator` estimates the model's uncertain
  constants from the last ``estimator_window`` s (the same pairing), and replans plan on the
  model with them (``estimated_constants`` in the diagnostics).
  With ``state_filter`` replans start from the state a
  :class:`~auv_bangbang.estimation.StateFilter` (an extended Kalman filter on the model each
  replan plans on, odometry noise ``filter_odom_noise``) estimates from the same odometry and
  fins, not from the latest noisy sample; with ``filter_disturbance`` that filter also
  estimates the disturbance accelerations (a random walk of ``disturbance_walk``) and the
  water current (``current_walk``), and replans plan on the model plus them, in that current,
  instead of an observer; with ``attribute_disturbance`` (the default) the disturbance is first
  explained by changes of the model's uncertain constants
  (:func:`~auv_bangbang.planning.attribute_disturbance`; in the diagnostics'
  ``estimated_constants``); with ``estimate_constants`` (``auto``: the model's default,
  :data:`~auv_bangbang.estimation.ESTIMATE_CONSTANTS`) the filter estimates those constants
  as states over the whole flight instead, and replans plan on them.

The solve runs in a worker process (:mod:`auv_bangbang.planning`), so it does not compete for
the interpreter lock; the structure search runs on ``solver_threads`` threads there. The
node spins a single-threaded executor; requests and replans are coroutines that await the
worker, so odometry, parameter requests and diagnostics keep being served meanwhile. (rclpy's
multi-threaded executor kept a core busy re-building its wait set and dropped odometry at 40
messages/s.) Requests and replans share one mutually exclusive callback group, so they are
served one at a time: a request that arrives during a solve waits and is answered after it. A
solve that exceeds ``time_budget`` + 30 s is abandoned (the worker is restarted) with a reason.
"""

from __future__ import annotations

from dataclasses import replace
import math
import os
import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry, Path
from nav_msgs.srv import GetPlan
import numpy as np
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from .auv_models import control_label, max_pitch_for, surfacing_problem
from .estimation import (
    ConstantsEstimator,
    DisturbanceEstimator,
    estimates_constants,
    StateFilter,
)
from .node_main import stop_requested
from .planning import (
    PLANNER_SEARCH,
    PlanWorker,
    ReplanRequest,
    request_model,
    SurfacingRequest,
    with_estimate,
    with_filter_estimate,
)
from .receding_horizon import fallback_options, final_arc_margin_deg, RecedingHorizon
from .ros_common import (
    diagnostic_array,
    ERROR,
    OK,
    Param,
    ParameterSet,
    run_node,
    WARN,
)
from .ros_convert import (
    LATCHED,
    odometry_state,
    path_message,
    pitch_of,
    pose_is_finite,
    schedule_message,
    seconds,
)
from .ros_model import model_from_parameters, MODEL_PARAMS
from .vehicle import DEFAULT_NOISE, SensorModel


PLANNER_PARAMS = MODEL_PARAMS + (
    Param('target_depth', 0.0, 'Nest depth (m): the default goal.', 0.0, 1000.0),
    Param('target_pitch_deg', 10.0, 'Pitch at the nest (deg): the default goal.', -45.0, 45.0),
    Param('path_spacing', 0.1, 'Time between poses of the returned path (s).', 0.005, 5.0),
    Param('world_frame', 'odom_ned', 'Frame of the plan and of given start poses.'),
    Param(
        'odom_wait',
        5.0,
        'A plan from the live state asked for before the first odometry waits this long '
        'for it (s of wall time), then fails with the reason.',
        0.0,
        600.0,
    ),
    Param(
        'replan_period',
        0.0,
        'Receding horizon: replan the plan in force from the latest odometry every this many '
        's of mission time (warm-started, the search as fallback); 0 = plan once (the paper).',
        0.0,
        600.0,
    ),
    Param(
        'replan_freeze',
        3.0,
        'No replans in the last this many s before the planned surfacing.',
        0.0,
        600.0,
    ),
    Param(
        'disturbance_observer',
        False,
        'Replans plan on the model plus the disturbance accelerations observed in the last '
        'observer_window s of odometry and fins (observer_fin_source).',
        read_only=True,
    ),
    Param(
        'constants_estimator',
        False,
        'Replans plan on the model with its uncertain constants estimated from the last '
        'estimator_window s of odometry and fins (observer_fin_source); instead of the '
        'disturbance observer.',
        read_only=True,
    ),
    Param(
        'state_filter',
        False,
        'Replans start from the Kalman-filtered odometry and fins (observer_fin_source) '
        'instead of the latest odometry.',
        read_only=True,
    ),
    Param(
        'filter_disturbance',
        False,
        'The state filter also estimates disturbance accelerations, and replans plan on the '
        'model plus them (implies state_filter; instead of the observer or estimator).',
        read_only=True,
    ),
    Param(
        'filter_odom_noise',
        list(DEFAULT_NOISE),
        "The state filter's odometry noise, standard deviations [depth m, pitch rad, u m/s, "
        "w m/s, q rad/s, x m] (sim_node's odom_noise order).",
        0.0,
        100.0,
        read_only=True,
    ),
    Param(
        'disturbance_walk',
        0.01,
        "How fast the filter's disturbance may change: random-walk spread of u', w' (m/s^2) "
        "and q' (rad/s^2) per square-root second.",
        1e-6,
        10.0,
        read_only=True,
    ),
    Param(
        'current_walk',
        1e-2,
        'With filter_disturbance the filter also estimates the water current [north, down] '
        '(m/s), a random walk of this spread (m/s per square-root second), and replans plan '
        'in it; 0 = no current estimate.',
        0.0,
        1.0,
        read_only=True,
    ),
    Param(
        'attribute_disturbance',
        True,
        "With filter_disturbance replans explain the filter's disturbance by changes of the "
        "model's uncertain constants at the filter's state and fin (so the fin's share turns "
        'with the fin), instead of planning it as a constant acceleration.',
        read_only=True,
    ),
    Param(
        'estimate_constants',
        'auto',
        "With filter_disturbance the filter also estimates the model's uncertain constants as "
        'states, from the whole flight, and replans plan on them (attribute_disturbance then '
        "does not apply); auto: the model's default (on for remus100, off for paper).",
        choices=('auto', 'on', 'off'),
        read_only=True,
    ),
    Param(
        'estimator_window',
        30.0,
        'Odometry the constants estimator uses (s of mission time).',
        1.0,
        600.0,
        read_only=True,
    ),
    Param(
        'observer_fin_source',
        'joint_states',
        "The observer's fin: joint_states (auv/joint_states, the stamped fin feedback, "
        'joint fin_joint) or fin_cmd (the latest auv/fin_cmd, for a vehicle without fin '
        'feedback).',
        choices=('joint_states', 'fin_cmd'),
        read_only=True,
    ),
    Param('fin_joint', 'stern_plane', 'Joint name of the fin on auv/joint_states.'),
    Param(
        'observer_window',
        3.0,
        'Odometry the disturbance observer uses (s of mission time).',
        0.2,
        60.0,
        read_only=True,
    ),
    Param(
        'final_arc_margin_deg',
        -1.0,
        'Replans plan the last arc this far inside the fin limit (deg), so the PID keeps '
        'authority in the final approach; -1 = model default (paper 0, remus100 3).',
        -1.0,
        10.0,
    ),
    Param(
        'replan_pitch_relax_deg',
        0.0,
        'When no replan reaches the target pitch, aim at the nearest pitch that can be reached, '
        'up to this far off (deg), rather than keep the plan in force; 0 = never.',
        0.0,
        30.0,
    ),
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
)


#: the /diagnostics status names: service requests, and receding-horizon replans
PLAN_STATUS = 'auv_bangbang: planner_node'
REPLAN_STATUS = 'auv_bangbang: planner_node receding horizon'


class PlanRequestError(ValueError):
    """A request that cannot be planned; the message is the reason."""


class PlannerNode(Node):
    """Plans on request; publishes the latched plan and diagnostics."""

    def __init__(self):
        super().__init__('planner_node')
        self.params = ParameterSet(self, PLANNER_PARAMS, check=self._check)
        self.model = model_from_parameters(self.params.values)
        self.constants = tuple(e for e in self.params['model_constants'] if e.strip())
        self.odom = None
        self.last_plan_stamp = -math.inf  # of the latest plan published
        self.requests = 0
        self.replans = 0
        # the plan in force (a plan from the live state) and its request: what replans refine
        self.horizon = RecedingHorizon(self.params['replan_period'], self.params['replan_freeze'])
        self.plan_job = None
        io_group = MutuallyExclusiveCallbackGroup()
        # requests and replans: one at a time (the group stays busy while a solve is awaited)
        plan_group = MutuallyExclusiveCallbackGroup()
        self.io_group = io_group
        self.path_pub = self.create_publisher(Path, 'auv/plan/path', LATCHED)
        self.schedule_pub = self.create_publisher(
            JointTrajectory, 'auv/plan/fin_schedule', LATCHED
        )
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(Odometry, 'auv/odom', self._on_odom, 10, callback_group=io_group)
        # the disturbance observer: odometry and the fin held up to it (by stamp from the fin
        # feedback, or the latest command)
        self.observer, self.fin = None, None
        if self.params['constants_estimator']:
            self.observer = ConstantsEstimator(self.model, self.params['estimator_window'])
        elif self.params['disturbance_observer']:
            self.observer = DisturbanceEstimator(self.model, self.params['observer_window'])
        self.state_filter = None
        if self.params['state_filter'] or self.params['filter_disturbance']:
            noise = SensorModel(noise=tuple(self.params['filter_odom_noise'])).state_noise()
            if self.params['filter_disturbance']:
                self.state_filter = StateFilter.offset_free(
                    self.model,
                    noise,
                    self.params['disturbance_walk'],
                    self.params['current_walk'],
                    estimates_constants(self.model.name, self.params['estimate_constants']),
                )
            else:
                self.state_filter = StateFilter(self.model, noise=noise)
        if self.observer is not None or self.state_filter is not None:
            if self.params['observer_fin_source'] == 'joint_states':
                self.create_subscription(
                    JointState, 'auv/joint_states', self._on_joints, 10, callback_group=io_group
                )
            else:
                self.create_subscription(
                    Float64, 'auv/fin_cmd', self._on_fin, 10, callback_group=io_group
                )
        self.create_service(
            GetPlan,
            'auv/plan_surfacing',
            self._on_request,
            callback_group=plan_group,
        )
        # replans are due on mission time (odometry stamps): the odometry callback wakes the
        # replan callback, which runs with the requests (one solve at a time); a slow wall-clock
        # check backs the wake up (a replan is never more than 0.5 s late), cheaply: a fast timer
        # would starve the odometry callbacks
        self.replan_wake = self.create_guard_condition(self._on_replan_due, plan_group)
        self.create_timer(
            0.5, self._on_replan_due, plan_group, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        self._warm_up()  # last: a constructor stopped before it leaves no worker behind
        self.get_logger().info(
            f'planning for model {self.model.name} ({self.model.description}); '
            'service auv/plan_surfacing ready'
        )

    @staticmethod
    def _check(values):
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
        if values['constants_estimator'] and values['disturbance_observer']:
            raise ValueError('choose constants_estimator or disturbance_observer, not both')
        if values['filter_disturbance'] and (
            values['constants_estimator'] or values['disturbance_observer']
        ):
            raise ValueError(
                'filter_disturbance estimates the disturbance itself: not with '
                'disturbance_observer or constants_estimator'
            )
        noise = values['filter_odom_noise']
        if len(noise) != 6 or not all(math.isfinite(v) and v >= 0 for v in noise):
            raise ValueError(
                f'filter_odom_noise must hold 6 standard deviations >= 0, got {list(noise)}'
            )

    def _warm_up(self):
        """Start the solver process and load its kernels now, not on the first request."""
        self.worker = PlanWorker()
        started = time.perf_counter()
        try:
            warming = self.worker.warm_up(
                self._request(
                    self.model.start,
                    self.params['target_pitch_deg'],
                    self.params['target_depth'],
                    None,
                )
            )
        except BaseException:  # stopped (Ctrl-C) or failed while starting: no worker left behind
            self.worker.shutdown(force=True)
            raise
        logger = self.get_logger()

        def report(future):  # (in the worker's manager thread; requests wait behind it)
            if future.cancelled():
                return
            if future.exception() is not None:
                logger.error(f'solver process failed to start: {future.exception()!r}')
            else:
                logger.info(f'solver process ready in {time.perf_counter() - started:.1f} s')

        warming.add_done_callback(report)

    def destroy_node(self):
        self.worker.shutdown()
        return super().destroy_node()

    def _estimators(self):
        return [e for e in (self.observer, self.state_filter) if e is not None]

    def _on_odom(self, msg: Odometry):
        self.odom = msg
        stamp, state = seconds(msg.header.stamp), odometry_state(msg)
        for estimator in self._estimators():
            if self.params['observer_fin_source'] == 'joint_states':
                estimator.measured(stamp, state)
            elif self.fin is not None:
                estimator.add(stamp, state, self.fin)
        if self._replan_due(msg):
            self.replan_wake.trigger()

    def _on_joints(self, msg: JointState):
        try:
            fin = msg.position[list(msg.name).index(self.params['fin_joint'])]
        except (ValueError, IndexError):
            return  # another joint's state, or no position
        for estimator in self._estimators():
            estimator.fin_applied(seconds(msg.header.stamp), float(fin))

    def _on_fin(self, msg: Float64):
        if math.isfinite(msg.data):
            self.fin = float(np.clip(msg.data, -self.model.fin_limit, self.model.fin_limit))

    def _request(self, x0, pitch_deg, depth, tolerance) -> SurfacingRequest:
        p = self.params.values
        options = {
            **PLANNER_SEARCH,  # what no parameter sets (shooting_polish, parallel_starts)
            'n_particles': p['n_particles'],
            'c1': p['c1'],
            'c2': p['c2'],
            'max_iterations': p['max_iterations'],
            'stall_tol': p['stall_tol'],
            'stall_iterations': p['stall_iterations'],
            'initial_switches': p['initial_switches'],
            'max_switches': p['max_switches'],
            'n_screen': p['n_screen'],
            'n_cuts': p['n_cuts'],
            'time_budget': p['time_budget'],
            'first_signs': tuple(int(v) for v in p['first_signs']),
            'threads': min(p['solver_threads'], os.cpu_count() or 1),
        }
        return SurfacingRequest(
            model=self.model.name,
            constants=self.constants,
            fin_limit=self.model.fin_limit - math.radians(p['plan_fin_margin_deg']),
            start=tuple(float(v) for v in x0),
            pitch_deg=float(pitch_deg),
            target_depth=float(depth),
            arc_lower=max(p['arc_lower'], 1e-9),
            arc_upper=p['arc_upper'] or None,
            tolerance=tolerance,
            options=options,
            seed=p['seed'],
            spacing=p['path_spacing'],
            max_pitch_deg=max_pitch_for(self.model.name, p['max_pitch_deg']),
        )

    # ---- request -> problem ---------------------------------------------------------------
    async def _start(self, request):
        """(start state, plan start time s, description)."""
        start = request.start
        if not start.header.frame_id:
            wait = self.params['odom_wait']
            started = time.monotonic()
            deadline = started + wait
            while self.odom is None and time.monotonic() < deadline:
                await self._sleep(min(0.05, deadline - time.monotonic()))  # odometry meanwhile
            # plans stamps strictly increase: an odometry newer than the last plan's, if one
            # comes within a second (a paused clock repeats its stamp)
            deadline = min(deadline, started + 1.0)
            while (
                self.odom is not None
                and seconds(self.odom.header.stamp) <= self.last_plan_stamp
                and time.monotonic() < deadline
            ):
                await self._sleep(min(0.02, deadline - time.monotonic()))
            if self.odom is None:
                raise PlanRequestError(
                    f'no odometry received on auv/odom within odom_wait = {wait:g} s: give a '
                    'start pose or start the simulator'
                )
            odom = self.odom
            x0 = odometry_state(odom)
            if not np.all(np.isfinite(x0)):
                raise PlanRequestError(f'the latest odometry is not finite: {x0.tolist()}')
            return x0, seconds(odom.header.stamp), 'live odometry'
        if start.header.frame_id != self.params['world_frame']:
            raise PlanRequestError(
                f'start pose frame {start.header.frame_id!r} is not {self.params["world_frame"]!r}'
            )
        if not pose_is_finite(start.pose):
            raise PlanRequestError('start pose has non-finite numbers')
        x0 = self.model.start.copy()
        x0[1] = x0[2] = 0.0
        x0[3] = pitch_of(start.pose.orientation)
        x0[4], x0[5] = start.pose.position.x, start.pose.position.z
        return x0, seconds(self.get_clock().now().to_msg()), 'given pose'

    def _job(self, request, x0) -> SurfacingRequest:
        goal = request.goal
        if goal.header.frame_id:
            if not pose_is_finite(goal.pose):
                raise PlanRequestError('goal pose has non-finite numbers')
            depth, pitch_deg = goal.pose.position.z, math.degrees(pitch_of(goal.pose.orientation))
        else:
            depth, pitch_deg = self.params['target_depth'], self.params['target_pitch_deg']
        tol = float(request.tolerance)
        if not math.isfinite(tol) or tol < 0:
            raise PlanRequestError(f'tolerance must be finite and >= 0, got {tol}')
        if x0[5] <= 0:
            raise PlanRequestError(f'the start is at or above the surface (depth {x0[5]:.3f} m)')
        if abs(x0[3]) >= math.radians(60):
            raise PlanRequestError(
                f'start pitch {math.degrees(x0[3]):.1f} deg is outside +-60 deg'
            )
        request = self._request(x0, pitch_deg, depth, tol or None)
        try:  # the same checks the worker makes, answered at once
            surfacing_problem(
                self.model,
                start=x0,
                pitch_deg=pitch_deg,
                target_depth=depth,
                arc_lower=request.arc_lower,
                arc_upper=request.arc_upper,
                tolerance=request.tolerance,
                max_pitch_deg=request.max_pitch_deg,
            )
        except ValueError as exc:
            raise PlanRequestError(str(exc).replace('surfacing: ', '')) from None
        return request

    # ---- service ----------------------------------------------------------------------------
    async def _on_request(self, request, response):
        self.requests += 1
        started = time.perf_counter()
        seed = self.params['seed']
        values = {'request': self.requests, 'seed': seed, 'model': self.model.name}
        try:
            x0, t0, origin = await self._start(request)
            values.update(start_state=x0, start_origin=origin, plan_stamp=t0)
            job = self._job(request, x0)
            values['max_pitch_deg'] = job.max_pitch_deg or 0.0  # the bound planned (0: none)
            try:
                result = await self._solve(job)
            except RuntimeError as exc:
                raise PlanRequestError(str(exc)) from None
            values.update(structures_tried=result['structures'], nfev=result['nfev'])
            if not result['success']:
                raise PlanRequestError(f'no plan: {result["message"]}')
        except PlanRequestError as exc:
            values['solve_time'] = time.perf_counter() - started
            self.get_logger().warn(f'request {self.requests} failed: {exc}')
            self._diagnose(ERROR, str(exc), values)
            response.plan = Path()
            return response
        except Exception as exc:  # noqa: BLE001 - the node must survive any request
            values['solve_time'] = time.perf_counter() - started
            self.get_logger().error(f'request {self.requests} failed unexpectedly: {exc!r}')
            self._diagnose(ERROR, f'internal error: {exc!r}', values)
            response.plan = Path()
            return response
        path = self._publish_plan(t0, result)
        if origin == 'live odometry':  # the vehicle's plan: the receding horizon refines it
            self.horizon.adopt(t0, result['arcs'], result['controls'], result['t_f'])
            self.plan_job = job
        else:  # a what-if from a given pose is not the vehicle's plan
            self.horizon.drop()
            self.plan_job = None
        values.update(
            t_f=result['t_f'],
            switch_times=result['switch_times'],
            controls=[control_label(u) for u in result['controls']],
            terminal_error=result['terminal_error'],
            solve_time=time.perf_counter() - started,
            solver_wall_time=result['wall_time'],
        )
        message = (
            f'plan found: t_f {result["t_f"]:.4f} s, {len(result["switch_times"])} switch(es) at '
            f'{np.round(result["switch_times"], 4).tolist()} s'
        )
        self.get_logger().info(
            f'request {self.requests}: {message} ({values["solve_time"]:.2f} s)'
        )
        self._diagnose(OK, message, values)
        response.plan = path
        return response

    def _publish_plan(self, t0: float, result: dict) -> Path:
        frame = self.params['world_frame']
        path = path_message(t0, result['times'], result['states'], frame)
        schedule = schedule_message(t0, result['fin_times'], result['fins'], frame)
        self.schedule_pub.publish(
            schedule
        )  # the schedule first: controllers pair it with the path
        self.path_pub.publish(path)
        self.last_plan_stamp = max(self.last_plan_stamp, t0)
        return path

    # ---- receding horizon -----------------------------------------------------------------
    def _replan_due(self, odom) -> bool:
        """Whether the plan in force is due a replan from odometry ``odom``."""
        horizon = self.horizon
        horizon.period = self.params['replan_period']
        horizon.freeze = self.params['replan_freeze']
        plan = horizon.plan
        if plan is None or horizon.period <= 0:
            return False
        x0, stamp = self._replan_start(odom)
        return bool(np.all(np.isfinite(x0)) and stamp > plan[0] and horizon.due(stamp, x0[5]))

    def _replan_start(self, odom):
        """Return (state, stamp) a replan from ``odom`` starts at: filtered, if filtering."""
        x0, stamp = odometry_state(odom), seconds(odom.header.stamp)
        if self.state_filter is not None:
            filtered = self.state_filter.state_at(stamp)
            if filtered is not None:
                x0 = filtered
        return x0, stamp

    async def _on_replan_due(self):
        odom = self.odom
        if odom is None or not self._replan_due(odom):
            return  # (woken twice for one replan, or the plan changed meanwhile)
        horizon = self.horizon
        x0, stamp = self._replan_start(odom)
        horizon.attempted(stamp)
        try:
            await self._replan(x0, stamp)
        except Exception as exc:  # noqa: BLE001 - the node must survive any replan
            if self._stopping():
                return  # shut down during the replan: nothing to report
            self.get_logger().error(f'replan {self.replans} failed unexpectedly: {exc!r}')
            self._diagnose(
                ERROR, f'internal error: {exc!r}', {'replan': self.replans}, REPLAN_STATUS
            )

    def _stopping(self) -> bool:
        return stop_requested() or not rclpy.ok(context=self.context)

    async def _replan(self, x0, stamp: float):
        """Replan the plan in force from ``x0`` (odometry, or filtered) at ``stamp``."""
        self.replans += 1
        started = time.perf_counter()
        old_stamp, arcs, controls, old_t_f = self.horizon.plan
        elapsed = self.horizon.elapsed(stamp)
        base = replace(
            self.plan_job,
            start=tuple(float(v) for v in x0),
            options=fallback_options(self.plan_job.options, self.horizon.period),
        )
        filtering = self.state_filter is not None and self.state_filter.n_disturbance
        if filtering:
            base = with_filter_estimate(
                base, self.state_filter, self.params['attribute_disturbance']
            )
        else:
            base = with_estimate(base, None if self.observer is None else self.observer.estimate())
        # what the model misses, as estimated (before any share of it goes to the constants)
        seen = self.state_filter.disturbance if filtering else None
        disturbance = list(base.disturbance) if seen is None else [float(v) for v in seen]
        if self.state_filter is not None and not self.state_filter.n_disturbance:
            self.state_filter.set_model(request_model(base))  # filter on with the replan's model
        job = ReplanRequest(
            base,
            tuple(arcs),
            tuple(controls),
            elapsed,
            math.radians(
                final_arc_margin_deg(self.model.name, self.params['final_arc_margin_deg'])
            ),
            self.params['replan_pitch_relax_deg'],
        )
        values = {
            'replan': self.replans,
            'plan_stamp': stamp,
            'elapsed': elapsed,
            'start_state': x0,
            'start_filtered': self.state_filter is not None and self.state_filter.x is not None,
            'model': self.model.name,
            'disturbance': disturbance,
            'planned_disturbance': list(base.disturbance),
            'current': list(base.current),
            'estimated_constants': [e for e in base.constants if e not in self.constants],
        }
        try:
            result = await self._solve(job)
            reason = None if result['success'] else result['message']
        except RuntimeError as exc:
            result, reason = {}, str(exc)
        if self._stopping():
            return  # the worker went down with the node
        values['solve_time'] = time.perf_counter() - started
        if reason is not None:
            message = f'replan {self.replans} failed, the plan in force stays: {reason}'
            self.get_logger().warn(message)
            self._diagnose(WARN, message, values, REPLAN_STATUS)
            return
        self._publish_plan(stamp, result)
        self.horizon.adopt(stamp, result['arcs'], result['controls'], result['t_f'])
        shift = stamp + result['t_f'] - (old_stamp + old_t_f)
        values.update(
            method=result['method'],
            pitch_deg=result['pitch_deg'],
            t_f=result['t_f'],
            t_f_shift=shift,
            switch_times=result['switch_times'],
            controls=[control_label(u) for u in result['controls']],
            terminal_error=result['terminal_error'],
            solver_wall_time=result['wall_time'],
        )
        message = (
            f'replan {self.replans} ({result["method"]}) at t = {stamp:.2f} s: '
            f'{result["t_f"]:.3f} s to go, surfacing moved {shift:+.3f} s'
            + (
                f', aiming at {result["pitch_deg"]:.3g} deg (the target is out of reach)'
                if result['method'] == 'relaxed'
                else ''
            )
        )
        self.get_logger().info(f'{message} ({values["solve_time"] * 1e3:.0f} ms)')
        self._diagnose(OK, message, values, REPLAN_STATUS)

    # ---- awaiting the worker ----------------------------------------------------------------
    def _wake_future(self) -> Future:
        """Return a Future whose completion, from any thread, wakes the executor's spin."""
        future = Future(executor=self.executor)
        future.add_done_callback(lambda _: None)  # (done callbacks are executor tasks)
        return future

    async def _wait(self, done: Future, seconds: float):
        """Serve other callbacks until ``done`` completes or ``seconds`` (wall clock) pass."""
        timer = self.create_timer(
            max(seconds, 1e-3),
            lambda: done.set_result(None),
            self.io_group,
            clock=Clock(clock_type=ClockType.STEADY_TIME),
        )
        try:
            await done
        finally:
            self.destroy_timer(timer)

    async def _sleep(self, seconds: float):
        """Let the executor serve other callbacks for ``seconds`` (wall clock)."""
        await self._wait(self._wake_future(), seconds)

    async def _solve(self, job) -> dict:
        """Solve ``job`` in the worker; RuntimeError (and a fresh worker) on failure or timeout."""
        timeout = self.params['time_budget'] + 30.0
        job_future = self.worker.submit(job)
        done = self._wake_future()
        job_future.add_done_callback(lambda _: done.set_result(None))
        await self._wait(done, timeout)
        if not job_future.done():
            self.worker.restart()
            raise RuntimeError(f'solver worker failed: no answer within {timeout:g} s')
        try:
            return job_future.result()
        except Exception as exc:  # noqa: BLE001 - broken pool, pickling: restart, report
            self.worker.restart()
            raise RuntimeError(f'solver worker failed: {exc!r}') from None

    def _diagnose(self, level, message, values, name=PLAN_STATUS):
        self.diag_pub.publish(
            diagnostic_array(
                self.get_clock().now().to_msg(),
                name,
                level,
                message,
                values,
                hardware_id=self.model.name,
            )
        )


def main(args=None) -> int:
    return run_node(PlannerNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
