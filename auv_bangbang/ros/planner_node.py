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
  (``trajectory_msgs/JointTrajectory``, joint ``stern_plane``, one point at the start and at every
  switch; a hold arc as a point every 0.02 s).  ``max_pitch_deg`` bounds |pitch| along the plan
  (default -1, the model's: 30 deg on remus100, none on paper;
  :func:`~auv_bangbang.vehicle.surfacing.max_pitch_for`).  A failed request leaves the last good
  plan in place.
* ``/diagnostics`` after every request: outcome or reason, t_f, switch times, terminal error,
  structures tried, solve wall time, seed, the pitch bound planned (``max_pitch_deg``, 0: none).
* guidance (parameter ``guidance``; ``closed_loop`` by default): a
  :class:`~auv_bangbang.guidance.guidance.Guidance` of that preset.  A plan from the live state
  is the plan in force, replanned every ``replan_period`` s (> 0) from the guidance's estimate
  on what its estimator learned, each new plan latched with its odometry's stamp and reported on
  ``/diagnostics`` (``planner_node receding horizon``); a failed replan keeps the plan in force.
  A plan from a given pose is a what-if: it ends replanning.  Plan stamps strictly increase.
* action ``auv/surface`` (``auv_bangbang_interfaces/action/Surface``): plan from the live state
  and fly the mission with feedback, a result and cancel (:mod:`auv_bangbang.ros.surface_server`).
* a managed (lifecycle) node: configure builds the guidance, subscribes, opens the service and
  starts the worker (warming its kernels); activate publishes and serves (inactive, requests and
  goals are answered with the reason); deactivate aborts the mission in flight and stops the
  replans; cleanup undoes configure.  ``autostart`` (true) configures and activates at start-up.

The solve runs in a worker process (:mod:`auv_bangbang.guidance.planning`), free of the
interpreter lock, the structure search on ``solver_threads`` threads there.  The node spins a
single-threaded executor; requests and replans are coroutines that await the worker, so odometry,
parameter requests and diagnostics are served meanwhile.  (rclpy's multi-threaded executor kept a
core busy re-building its wait set and dropped odometry at 40 messages/s.)  Requests and replans
share one mutually exclusive callback group, so they are served one at a time: a request that
arrives during a solve is answered after it.  A solve that exceeds ``time_budget`` + 30 s is
abandoned (the worker is restarted) with a reason.  docs/nodes.md has the whole contract.
"""

from __future__ import annotations

import math
import time

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry, Path
from nav_msgs.srv import GetPlan
import numpy as np
import rclpy
from rclpy.callback_groups import MutuallyExclusiveCallbackGroup
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from .awaiting import AwaitsWorker
from .common import (
    autostart,
    diagnostic_array,
    ERROR,
    OK,
    ParameterSet,
    run_node,
    transition,
    WARN,
)
from .convert import (
    LATCHED,
    odometry_state,
    path_message,
    pitch_of,
    pose_is_finite,
    schedule_message,
    seconds,
)
from .model_params import model_from_parameters
from .node_main import stop_requested
from .plan_request import checked_request, PlanRequestError, surfacing_request
from .planner_params import check_planner, guidance_from_parameters, PLANNER_PARAMS
from .surface_server import SurfaceServer
from ..guidance.guidance import Guidance, Replan
from ..guidance.planning import PlanWorker
from ..guidance.presets import guidance_settings
from ..vehicle.surfacing import control_label
from ..vehicle.truth import SensorModel


#: the parameters a running guidance takes up (the estimator's are read-only)
_LIVE_GUIDANCE = {
    'replan_period',
    'replan_freeze',
    'final_arc_margin_deg',
    'pitch_relax_deg',
    'replan_hold_bandwidth',
    'replan_global',
    'first_arc_relax_deg',
    'switch_lead',
    'replan_lookahead',
}


#: the /diagnostics status names: service requests, and receding-horizon replans
PLAN_STATUS = 'auv_bangbang: planner_node'
REPLAN_STATUS = 'auv_bangbang: planner_node receding horizon'


class PlannerNode(AwaitsWorker, LifecycleNode):
    """Plans on request; publishes the latched plan and diagnostics; flies Surface goals."""

    def __init__(self):
        super().__init__('planner_node')
        self.params = ParameterSet(
            self, PLANNER_PARAMS, check=check_planner, on_change=self._on_change
        )
        self.model = model_from_parameters(self.params.values)
        self.constants = tuple(e for e in self.params['model_constants'] if e.strip())
        self.odom = None
        self.last_plan_stamp = -math.inf  # of the latest plan published
        self.requests = 0
        self.active = False
        self.guidance = None  # the plan in force and its replans (configure)
        self.worker = None
        self.entities = []  # what configure made and cleanup destroys
        self.last_replan = ''  # the latest replan's outcome, for the Surface feedback
        self.fin = None  # the latest fin command (observer_fin_source fin_cmd)
        self.io_group = MutuallyExclusiveCallbackGroup()
        # requests and replans: one at a time (the group stays busy while a solve is awaited)
        self.plan_group = MutuallyExclusiveCallbackGroup()
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.surface = SurfaceServer(self)  # (it answers goals in every state)
        autostart(self)

    # ---- lifecycle --------------------------------------------------------------------------
    @transition
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.guidance = self.configured_guidance()
        io_group, plan_group = self.io_group, self.plan_group
        self.path_pub = self.create_lifecycle_publisher(Path, 'auv/plan/path', LATCHED)
        self.schedule_pub = self.create_lifecycle_publisher(
            JointTrajectory, 'auv/plan/fin_schedule', LATCHED
        )
        self.entities = [
            self.create_subscription(
                Odometry, 'auv/odom', self._on_odom, 10, callback_group=io_group
            ),
            # the estimator's fin (a Surface goal may fly another guidance than the node's)
            self.create_subscription(
                JointState, 'auv/joint_states', self._on_joints, 10, callback_group=io_group
            )
            if self.params['observer_fin_source'] == 'joint_states'
            else self.create_subscription(
                Float64, 'auv/fin_cmd', self._on_fin, 10, callback_group=io_group
            ),
            self.create_service(
                GetPlan, 'auv/plan_surfacing', self._on_request, callback_group=plan_group
            ),
            # replans are due on mission time (odometry stamps): the odometry callback wakes
            # the replan callback, which runs with the requests (one solve at a time); a slow
            # wall-clock check backs the wake up (a replan is never more than 0.5 s late),
            # cheaply: a fast timer would starve the odometry callbacks
            self.create_timer(
                0.5,
                self._on_replan_due,
                plan_group,
                clock=Clock(clock_type=ClockType.STEADY_TIME),
            ),
        ]
        self.replan_wake = self.create_guard_condition(self._on_replan_due, plan_group)
        self._warm_up()  # last: a configure stopped before it leaves no worker behind
        self.get_logger().info(f'configured: model {self.model.name} ({self.model.description})')
        return TransitionCallbackReturn.SUCCESS

    @transition
    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = True
        self.get_logger().info('active: service auv/plan_surfacing and action auv/surface ready')
        return super().on_activate(state)

    @transition
    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.surface.abort('planner_node was deactivated')  # withdraws its plan (still active)
        self.active = False
        self.guidance.drop()  # no replans
        self.get_logger().info('inactive: no replans; requests and goals answered with a reason')
        return super().on_deactivate(state)

    @transition
    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self._destroy_configured()
        return TransitionCallbackReturn.SUCCESS

    @transition
    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.active:
            self.on_deactivate(state)
        if self.worker is not None:
            self._destroy_configured()
        return TransitionCallbackReturn.SUCCESS

    def _destroy_configured(self) -> None:
        for entity in self.entities:
            destroy = {
                'Subscription': self.destroy_subscription,
                'Service': self.destroy_service,
                'Timer': self.destroy_timer,
            }[type(entity).__name__]
            destroy(entity)
        self.entities = []
        self.destroy_guard_condition(self.replan_wake)
        self.destroy_lifecycle_publisher(self.path_pub)
        self.destroy_lifecycle_publisher(self.schedule_pub)
        self.worker.shutdown()
        self.worker = None
        self.guidance = None

    def configured_guidance(self, preset: str = '') -> Guidance:
        """Return a fresh guidance: the parameters' (``preset`` empty), or a preset's own."""
        noise = SensorModel(noise=tuple(self.params['filter_odom_noise'])).state_noise()
        if preset:
            settings = guidance_settings(preset)
        else:
            settings = guidance_from_parameters(self.params.values)
        return Guidance.for_model(settings, self.model, noise)

    def _on_change(self, names: set) -> None:
        goal_preset = self.surface.own_guidance is not None  # a goal flies its own preset
        if names & _LIVE_GUIDANCE and self.guidance is not None and not goal_preset:
            self.guidance.configure(guidance_from_parameters(self.params.values))

    def _warm_up(self):
        """Start the solver process and load its kernels now, not on the first request."""
        self.worker = PlanWorker()
        started = time.perf_counter()
        try:
            warming = self.worker.warm_up(
                surfacing_request(
                    self.params.values,
                    self.model,
                    self.constants,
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
        self.surface.server.destroy()
        if self.worker is not None:
            self.worker.shutdown()
        return super().destroy_node()

    def _on_odom(self, msg: Odometry):
        self.odom = msg
        stamp, state = seconds(msg.header.stamp), odometry_state(msg)
        if self.params['observer_fin_source'] == 'joint_states':
            self.guidance.measured(stamp, state)
        elif self.fin is not None:
            self.guidance.add(stamp, state, self.fin)
        self.surface.measured(msg, stamp, state)
        if self.active and self.guidance.due(stamp, state):
            self.replan_wake.trigger()

    def _on_joints(self, msg: JointState):
        try:
            fin = msg.position[list(msg.name).index(self.params['fin_joint'])]
        except (ValueError, IndexError):
            return  # another joint's state, or no position
        self.guidance.fin_applied(seconds(msg.header.stamp), float(fin))

    def _on_fin(self, msg: Float64):
        if math.isfinite(msg.data):
            self.fin = float(np.clip(msg.data, -self.model.fin_limit, self.model.fin_limit))

    # ---- request -> problem ---------------------------------------------------------------
    async def start_of(self, request):
        """(start state, plan start time s, description)."""
        start = request.start
        if not start.header.frame_id:
            wait = self.params['odom_wait']
            started = time.monotonic()
            deadline = started + wait
            while self.odom is None and time.monotonic() < deadline:
                await self.sleep(min(0.05, deadline - time.monotonic()))  # odometry meanwhile
            # plans stamps strictly increase: an odometry newer than the last plan's, if one
            # comes within a second (a paused clock repeats its stamp)
            deadline = min(deadline, started + 1.0)
            while (
                self.odom is not None
                and seconds(self.odom.header.stamp) <= self.last_plan_stamp
                and time.monotonic() < deadline
            ):
                await self.sleep(min(0.02, deadline - time.monotonic()))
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

    def job(self, goal, x0, tolerance: float = 0.0, max_pitch_deg=None):
        """Return the checked request from ``x0`` to ``goal`` (a pose; PlanRequestError)."""
        return checked_request(
            self.params.values, self.model, self.constants, x0, goal, tolerance, max_pitch_deg
        )

    # ---- service ----------------------------------------------------------------------------
    async def _on_request(self, request, response):
        self.requests += 1
        started = time.perf_counter()
        seed = self.params['seed']
        values = {'request': self.requests, 'seed': seed, 'model': self.model.name}
        try:
            x0, t0, origin = await self.start_of(request)
            if not self.active:
                raise PlanRequestError('planner_node is not active: activate it first')
            values.update(start_state=x0, start_origin=origin, plan_stamp=t0)
            job = self.job(request.goal, x0, request.tolerance)
            values['max_pitch_deg'] = job.max_pitch_deg or 0.0  # the bound planned (0: none)
            try:
                result = await self.solve(job)
            except RuntimeError as exc:
                raise PlanRequestError(str(exc)) from None
            values.update(structures_tried=result['structures'], nfev=result['nfev'])
            if not result['success']:
                raise PlanRequestError(f'no plan: {result["message"]}')
        except PlanRequestError as exc:
            values['solve_time'] = time.perf_counter() - started
            self.get_logger().warn(f'request {self.requests} failed: {exc}')
            self.diagnose(ERROR, str(exc), values)
            response.plan = Path()
            return response
        except Exception as exc:  # noqa: BLE001 - the node must survive any request
            values['solve_time'] = time.perf_counter() - started
            self.get_logger().error(f'request {self.requests} failed unexpectedly: {exc!r}')
            self.diagnose(ERROR, f'internal error: {exc!r}', values)
            response.plan = Path()
            return response
        if origin == 'live odometry':  # the vehicle's plan: the guidance refines it
            path = self.publish_plan(t0, result)
            self.guidance.start(t0, job, result)
        elif self.surface.flying:  # a what-if during a mission: answered, not flown
            path = path_message(t0, result['times'], result['states'], self.params['world_frame'])
        else:  # a what-if from a given pose is not the vehicle's plan
            path = self.publish_plan(t0, result)
            self.guidance.drop()
        self.report_plan(f'request {self.requests}', values, result, started)
        response.plan = path
        return response

    def report_plan(self, label: str, values: dict, result: dict, started: float) -> None:
        """Log and publish on /diagnostics the plan ``result`` found for ``label``."""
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
        self.get_logger().info(f'{label}: {message} ({values["solve_time"]:.2f} s)')
        self.diagnose(OK, message, values)

    def publish_plan(self, t0: float, result: dict) -> Path:
        frame = self.params['world_frame']
        path = path_message(t0, result['times'], result['states'], frame)
        schedule = schedule_message(t0, result['fin_times'], result['fins'], frame)
        self.schedule_pub.publish(schedule)  # first: controllers pair it with the path
        self.path_pub.publish(path)
        self.last_plan_stamp = max(self.last_plan_stamp, t0)
        return path

    def withdraw_plan(self) -> None:
        """Drop the plan in force and withdraw it (an empty path): controllers go idle."""
        self.guidance.drop()
        frame = self.params['world_frame']  # stamped with the mission time of the odometry
        stamp = self.get_clock().now().to_msg() if self.odom is None else self.odom.header.stamp
        empty_path, empty_schedule = Path(), JointTrajectory()
        empty_path.header.frame_id = empty_schedule.header.frame_id = frame
        empty_path.header.stamp = empty_schedule.header.stamp = stamp
        self.schedule_pub.publish(empty_schedule)
        self.path_pub.publish(empty_path)

    # ---- receding horizon -----------------------------------------------------------------
    async def _on_replan_due(self):
        odom = self.odom
        if odom is None or not self.active:
            return
        stamp, state = seconds(odom.header.stamp), odometry_state(odom)
        if not self.guidance.due(stamp, state):
            return  # (woken twice for one replan, or the plan changed meanwhile)
        replan = self.guidance.replan(stamp, state)
        try:
            await self._replan(replan)
        except Exception as exc:  # noqa: BLE001 - the node must survive any replan
            if self.stopping():
                return  # shut down during the replan: nothing to report
            number = self.guidance.replans
            self.get_logger().error(f'replan {number} failed unexpectedly: {exc!r}')
            self.diagnose(ERROR, f'internal error: {exc!r}', {'replan': number}, REPLAN_STATUS)

    def stopping(self) -> bool:
        """Return whether the node is shutting down (a solve's answer has no one to go to)."""
        return stop_requested() or not rclpy.ok(context=self.context)

    async def _replan(self, replan: Replan):
        """Solve ``replan`` in the worker; publish the plan it gives, or say why not."""
        started = time.perf_counter()
        guidance = self.guidance  # a cancel or a new goal may replace or drop it meanwhile
        number, stamp = guidance.replans, replan.stamp
        before = guidance.planned_surfacing
        values = {
            'replan': number,
            'plan_stamp': stamp,
            **replan.report(),
            'model': self.model.name,
        }
        try:
            result = await self.solve(replan.request)
            reason = None if result['success'] else result['message']
        except RuntimeError as exc:
            result, reason = {}, str(exc)
        if self.stopping():
            return  # the worker went down with the node
        values['solve_time'] = time.perf_counter() - started
        if guidance is not self.guidance or guidance.plan is None or not self.active:
            self.last_replan = f'replan {number} discarded: the plan was dropped meanwhile'
            self.get_logger().info(self.last_replan)
            return
        now = stamp if self.odom is None else seconds(self.odom.header.stamp)
        if not guidance.adopt(stamp, result, now):
            message = f'replan {number} failed, the plan in force stays: {reason}'
            self.last_replan = message
            self.get_logger().warn(message)
            self.diagnose(WARN, message, values, REPLAN_STATUS)
            return
        self.publish_plan(stamp, result)
        shift = self.guidance.planned_surfacing - before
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
            f'replan {number} ({result["method"]}) at t = {stamp:.2f} s: '
            f'{result["t_f"]:.3f} s to go, surfacing moved {shift:+.3f} s'
            + (
                f', aiming at {result["pitch_deg"]:.3g} deg (the target is out of reach)'
                if result['method'] == 'relaxed'
                else ''
            )
        )
        self.get_logger().info(f'{message} ({values["solve_time"] * 1e3:.0f} ms)')
        self.last_replan = message
        self.diagnose(OK, message, values, REPLAN_STATUS)

    def diagnose(self, level, message, values, name=PLAN_STATUS):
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
