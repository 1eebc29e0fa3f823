"""
``planner_node``'s ``auv/surface`` action: fly a surfacing mission, follow it, cancel it.

A goal (``auv_bangbang_interfaces/action/Surface``) plans from the live odometry to its target
(empty: the configured nest) with its guidance preset (empty: the node's) and pitch bound,
publishes that plan (the plan in force, refined by the receding horizon) and watches the
mission with a :class:`~auv_bangbang.guidance.monitor.MissionMonitor`:

* feedback once a second of mission time: the odometry's stamp, depth and pitch, the planned
  time to go, the replans attempted and failed, the last replan's outcome;
* the goal succeeds when the vehicle surfaces within ``surface_pitch_tolerance_deg`` of the
  target pitch, and aborts otherwise, the result's ``reason`` and ``reason_text`` saying why
  (no plan, off target, diverged, odometry lost, timed out, aborted by a deactivation);
* after the result, where the guidance learned the vehicle (``closed_loop``), the optimum from
  the mission's start on the model as learned is solved and published on ``/diagnostics``
  (``learned_t_f``, s; NaN: no plan), which the vehicle's own optimum tells the learned model's
  error by (the goal's last status says ``learned_optimum`` pending or none);
* a cancel drops the plan in force at once: replans stop, the plan is withdrawn (an empty path
  on ``auv/plan/path``, on which ``pid_node`` commands its idle fin), the result says canceled;
* one goal flies at a time: a goal that arrives while one flies is rejected (cancel first), as
  is a goal on a node that is not active, or with a target, preset or bound that cannot be
  planned; the reason is logged and published on ``/diagnostics`` (status
  ``auv_bangbang: planner_node surface``).

Rejecting rather than preempting keeps the mission in flight under one client's control: a
second script cannot take over a vehicle that is surfacing, and the first keeps its result.
"""

from __future__ import annotations

import math
import time
from typing import Optional

from auv_bangbang_interfaces.action import Surface
from nav_msgs.srv import GetPlan
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup

from .common import ERROR, OK, WARN
from .convert import odometry_state
from .plan_request import PlanRequestError
from ..guidance.monitor import MissionMonitor, MissionOutcome
from ..guidance.presets import GUIDANCE


__all__ = ['SurfaceServer', 'SURFACE_STATUS']

#: the /diagnostics status name of the Surface action's events
SURFACE_STATUS = 'auv_bangbang: planner_node surface'
#: how often (s of wall time) a mission in flight checks for cancels and lost odometry
WATCH_PERIOD = 0.1


class SurfaceServer:
    """The ``auv/surface`` action server of ``node`` (a :class:`PlannerNode`)."""

    def __init__(self, node):
        self.node = node
        self.flying = False  # a goal is accepted and not finished
        self.monitor: Optional[MissionMonitor] = None
        self.outcome: Optional[MissionOutcome] = None
        self.done = None  # a wake future: the mission is over
        self.goals = 0
        self.handle = None  # the goal in flight's handle
        self.own_guidance = None  # a goal's own preset's guidance, while it flies
        self.counts = (0, 0)  # the guidance's replans (attempted, failed) when the mission began
        self.first_request = None  # the request of the mission's first plan
        self.server = ActionServer(
            node,
            Surface,
            'auv/surface',
            execute_callback=self._execute,
            goal_callback=self._on_goal,
            cancel_callback=self._on_cancel,
            callback_group=ReentrantCallbackGroup(),  # a cancel is served while a goal flies
        )

    # ---- goals --------------------------------------------------------------------------
    def _reject(self, reason: str) -> GoalResponse:
        self.node.get_logger().warn(f'Surface goal rejected: {reason}')
        self._report(ERROR, f'goal rejected: {reason}', {})
        return GoalResponse.REJECT

    def _on_goal(self, goal) -> GoalResponse:
        node = self.node
        if not node.active:
            state = 'unconfigured' if node.worker is None else 'inactive'
            return self._reject(f'planner_node is {state}: configure and activate it first')
        if self.flying:
            return self._reject('a mission is flying: cancel it first (one goal at a time)')
        if goal.guidance and goal.guidance not in GUIDANCE:
            return self._reject(f'guidance {goal.guidance!r} is not one of {list(GUIDANCE)}')
        if not math.isfinite(goal.max_pitch_deg):
            return self._reject(f'the pitch bound must be finite, got {goal.max_pitch_deg}')
        if node.odom is not None:  # the whole request, checked from the latest odometry
            try:
                node.job(goal.target, odometry_state(node.odom), 0.0, self._bound(goal))
            except PlanRequestError as exc:
                return self._reject(str(exc))
        # accepted: no second goal until this one ends; a cancel from now on counts
        self.flying, self.monitor, self.outcome, self.done = True, None, None, None
        return GoalResponse.ACCEPT

    @staticmethod
    def _bound(goal) -> Optional[float]:
        return None if goal.max_pitch_deg < 0 else float(goal.max_pitch_deg)

    def _on_cancel(self, _goal_handle) -> CancelResponse:
        if self.flying and self.monitor is not None:
            self.node.withdraw_plan()  # now: the fin idles within one control period
        self._finish(MissionOutcome('canceled', 'canceled by the client'))
        return CancelResponse.ACCEPT

    def abort(self, reason: str) -> None:
        """End the mission in flight (if any) with ``aborted``; its plan is withdrawn."""
        if self.flying:
            if self.monitor is not None:
                self.node.withdraw_plan()
            self._finish(MissionOutcome('aborted', reason))

    def _finish(self, outcome: MissionOutcome) -> None:
        if self.outcome is None:
            self.outcome = outcome
        if self.done is not None and not self.done.done():
            self.done.set_result(None)

    # ---- the mission ----------------------------------------------------------------------
    def measured(self, msg, stamp: float, state) -> None:
        """Take an odometry (from the node's callback): end or report the mission."""
        monitor = self.monitor
        if monitor is None or self.outcome is not None:
            return
        monitor.plan_in_force(self.node.guidance.planned_surfacing)
        outcome = monitor.measured(stamp, state, time.monotonic())
        if outcome is not None:
            if not outcome.surfaced:
                self.node.withdraw_plan()  # a lost mission: no plan left to fly
            else:
                self.node.guidance.drop()  # surfaced: no more replans
            self._finish(outcome)
        elif monitor.feedback_due() and self.handle is not None:
            replans, failed = self._replans(self.node.guidance)
            self.handle.publish_feedback(
                Surface.Feedback(
                    stamp=msg.header.stamp,
                    depth=float(state[5]),
                    pitch_deg=math.degrees(float(state[3])),
                    time_to_go=monitor.time_to_go(stamp),
                    replans=replans,
                    failed_replans=failed,
                    last_replan=self.node.last_replan,
                )
            )

    async def _execute(self, handle):
        node = self.node
        self.goals += 1
        self.handle = handle
        result = Surface.Result(
            surfacing_time=math.nan,
            surface_pitch_deg=math.nan,
            planned_time=math.nan,
            final_planned_time=math.nan,
        )
        try:
            await self._fly(handle.request, result)
        except Exception as exc:  # noqa: BLE001 - the node must survive any goal
            node.get_logger().error(f'Surface goal failed unexpectedly: {exc!r}')
            self._finish(MissionOutcome('aborted', f'internal error: {exc!r}'))
        outcome = self.outcome
        if self.monitor is not None:
            result.replans, result.failed_replans = self._replans(node.guidance)
            result.final_planned_time = self.monitor.planned_surfacing - self.monitor.stamp
        learned = self._learned(node.guidance) if self.monitor is not None else None
        if self.own_guidance is not None and node.guidance is not None:
            node.guidance = node.configured_guidance()  # the node's own guidance again
            self.own_guidance = None
        result.surfaced = outcome.surfaced
        result.surfacing_time = outcome.surfacing_time
        result.surface_pitch_deg = outcome.pitch_at_surface_deg
        result.reason, result.reason_text = outcome.index, outcome.text
        if outcome.code == 'canceled':
            handle.canceled()
        elif outcome.succeeded:
            handle.succeed()
        else:
            handle.abort()
        level = OK if outcome.succeeded else (WARN if outcome.code == 'canceled' else ERROR)
        self._report(
            level,
            f'goal {self.goals}: {outcome.code}: {outcome.text}',
            {
                'outcome': outcome.code,
                'surfacing_time': result.surfacing_time,
                'pitch_at_surface_deg': result.surface_pitch_deg,
                'planned_time': result.planned_time,
                'final_planned_time': result.final_planned_time,
                'replans': result.replans,
                'failed_replans': result.failed_replans,
                'learned_optimum': 'pending' if learned is not None else 'none',
            },
        )
        if learned is not None:  # solved after the result: the client does not wait for it
            node.executor.create_task(self._report_learned, self.goals, learned)
        node.get_logger().info(f'Surface goal {self.goals}: {outcome.code}: {outcome.text}')
        self.handle = self.monitor = None
        self.flying = False
        return result

    def _learned(self, guidance):
        """Return the mission's first request on the vehicle as learned, or None."""
        if guidance is None or self.first_request is None:
            return None
        try:
            return guidance.learned_request(self.first_request)
        except Exception as exc:  # noqa: BLE001 - a diagnostic must not lose the result
            self.node.get_logger().warn(f'no learned model to report: {exc!r}')
            return None

    async def _report_learned(self, goal: int, request) -> None:
        """Solve the learned model's optimum from the mission's start; report it."""
        node = self.node
        node.get_logger().info(f"Surface goal {goal}: solving the learned model's optimum")
        try:
            try:
                plan = await node.solve(request)
                t_f = float(plan['t_f']) if plan['success'] else math.nan
                text = f'{t_f:.3f} s' if plan['success'] else f'none: {plan["message"]}'
            except RuntimeError as exc:
                t_f, text = math.nan, f'none: {exc}'
            if node.stopping():
                return
            message = f"goal {goal}: the learned model's optimum from the start: {text}"
            node.get_logger().info(f'Surface {message}')
            self._report(
                OK if math.isfinite(t_f) else WARN, message, {'goal': goal, 'learned_t_f': t_f}
            )
        except Exception as exc:  # noqa: BLE001 - the node must survive its diagnostics
            node.get_logger().warn(f'goal {goal}: learned optimum not reported: {exc!r}')

    def _replans(self, guidance) -> tuple:
        """Return this mission's replans: (attempted, failed)."""
        return guidance.replans - self.counts[0], guidance.failures - self.counts[1]

    async def _fly(self, goal, result) -> None:
        """Plan, publish, then watch until the mission is over (``self.outcome``)."""
        node = self.node
        self.own_guidance = None
        self.first_request = None
        if self.outcome is not None:  # canceled before it started
            return
        started = time.perf_counter()
        values = {'goal': self.goals, 'seed': node.params['seed'], 'model': node.model.name}
        try:
            x0, t0, origin = await node.start_of(GetPlan.Request())  # the live odometry
            values.update(start_state=x0, start_origin=origin, plan_stamp=t0)
            job = node.job(goal.target, x0, 0.0, self._bound(goal))
            values['max_pitch_deg'] = job.max_pitch_deg or 0.0
            plan = await node.solve(job)
        except (PlanRequestError, RuntimeError) as exc:
            self._finish(MissionOutcome('no plan', str(exc)))
            return
        values.update(structures_tried=plan['structures'], nfev=plan['nfev'])
        if self.outcome is not None:  # canceled or deactivated during the solve
            return
        if not plan['success']:
            self._finish(MissionOutcome('no plan', f'no plan: {plan["message"]}'))
            return
        if goal.guidance:  # this goal's preset, for this mission
            self.own_guidance = node.guidance = node.configured_guidance(goal.guidance)
        node.publish_plan(t0, plan)
        node.guidance.start(t0, job, plan)
        self.first_request = job
        self.counts = (node.guidance.replans, node.guidance.failures)
        node.report_plan(f'Surface goal {self.goals}', values, plan, started)
        node.last_replan = ''
        result.planned_time = plan['t_f']
        params = node.params
        self.monitor = MissionMonitor(
            t0,
            t0 + plan['t_f'],
            job.pitch_deg,
            params['surface_pitch_tolerance_deg'],
            params['surface_depth'],
            params['mission_give_up_factor'],
            odom_timeout=params['mission_odom_timeout'],
            clock=time.monotonic(),
        )
        node.get_logger().info(
            f'Surface goal {self.goals}: flying a {plan["t_f"]:.3f} s plan to '
            f'{job.target_depth:g} m at {job.pitch_deg:g} deg'
        )
        while self.outcome is None:
            self.done = node.wake_future()
            await node.wait(self.done, WATCH_PERIOD)  # the end, or a look at the watchdog
            lost = self.monitor.odometry_lost(time.monotonic())
            if self.outcome is None and lost is not None:
                node.withdraw_plan()
                self._finish(lost)

    def _report(self, level, message: str, values: dict) -> None:
        self.node.diagnose(level, message, values, SURFACE_STATUS)
