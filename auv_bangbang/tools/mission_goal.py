"""
A mission's steps through the Surface action: send the goal, wait for its plan, wait for the end.

:class:`SurfaceGoalSteps` is a part of :class:`~auv_bangbang.tools.mission.Mission` (it uses
the mission's probe, records and progress); the demo flies its mission this way.
"""

from __future__ import annotations

import math
import time


__all__ = ['MissionError', 'STAGE_TIMEOUT', 'SurfaceGoalSteps']

STAGE_TIMEOUT = 90.0  # s of wall time for start-up and for a plan


class MissionError(RuntimeError):
    """A stage of the mission failed; the message says which and why."""


class SurfaceGoalSteps:
    """The Surface goal steps of a :class:`~auv_bangbang.tools.mission.Mission`."""

    def surface(self, goal=None, timeout: float = STAGE_TIMEOUT):
        """
        Send a Surface goal (default: the nest, the node's guidance); return its plan's Path.

        The goal plans from the live state; this waits for the plan it publishes (the goal
        then flies: :meth:`tune`, :meth:`go`, :meth:`wait_result`).  MissionError with the
        reason if the goal is rejected or finds no plan.
        """
        from auv_bangbang_interfaces.action import Surface

        from ..ros.convert import path_profile, seconds

        self.say('plan', 'sending a Surface goal to /auv/surface (start: live odometry)')
        paths, before = len(self.paths), len(self.diagnostics)
        self.feedback, self.action_result = [], None
        handle = self.probe.send_goal(
            Surface, '/auv/surface', goal or Surface.Goal(), self.feedback, timeout
        )
        if not handle.accepted:
            self.probe.spin_until(lambda: self._status(before, 'surface'), 5.0)
            status = self._status(before, 'surface')
            raise MissionError(
                f'the Surface goal was rejected: {status[-1].message if status else "?"}'
            )
        self.goal = handle
        result = handle.get_result_async()
        new_plan = lambda: any(p.poses for p in self.paths[paths:])  # noqa: E731
        self.probe.spin_until(lambda: new_plan() or result.done(), timeout)
        if not new_plan():
            outcome = result.result().result.reason_text if result.done() else 'no answer'
            raise MissionError(f'the Surface goal found no plan: {outcome}')
        self.probe.spin_until(lambda: self._planner_status(before), 5.0)
        status = self._planner_status(before)
        self.planner_values = {kv.key: kv.value for kv in status[-1].values} if status else {}
        path = next(p for p in reversed(self.paths[paths:]) if p.poses)
        self.plan_path, self.plan_stamp = path, seconds(path.header.stamp)
        self.say(
            'plan',
            f't_f {path_profile(path)[0][-1]:.3f} s, switches at '
            f'{self.planner_values.get("switch_times", "?")} s, solved in '
            f'{float(self.planner_values.get("solve_time", "nan")):.2f} s',
        )
        return path

    def wait_result(self, sim_timeout: float):
        """
        Spin until the Surface goal ends; return its (status, result) and keep it.

        ``sim_timeout`` (s of simulated time) bounds the wait on the wall clock (the node's
        own give-up time ends the goal first); TimeoutError past that.
        """
        from action_msgs.msg import GoalStatus

        wait = sim_timeout / self.rtf * 3 + 60
        before = len(self.diagnostics)
        future = self.goal.get_result_async()
        next_report = time.monotonic()

        def done():
            nonlocal next_report
            if time.monotonic() >= next_report and self.feedback:
                next_report += 1.0
                f = self.feedback[-1]
                self.say(
                    'track',
                    f'depth {f.depth:7.2f} m  pitch {f.pitch_deg:6.2f} deg  '
                    f'{f.time_to_go:6.2f} s to go, {f.replans} replans ({f.failed_replans} '
                    'failed)',
                )
            return future.done()

        if not self.probe.spin_until(done, wait):
            raise MissionError(f'the Surface goal gave no result within {wait:.0f} s')
        answer = future.result()
        self.action_result = (answer.status, answer.result)
        names = {GoalStatus.STATUS_SUCCEEDED: 'succeeded', GoalStatus.STATUS_ABORTED: 'aborted'}
        self.say(
            'end',
            f'{names.get(answer.status, "canceled")}: {answer.result.reason_text}',
        )
        self.probe.spin_for(0.3)  # the last states and diagnostics
        self.learned_t_f = self._learned_optimum(before)
        return self.action_result

    def _learned_optimum(self, since: int, timeout: float = STAGE_TIMEOUT):
        """Wait for the learned model's optimum the planner solves after a goal (s, or None)."""

        def values():
            return [
                {kv.key: kv.value for kv in s.values} for s in self._status(since, 'surface')
            ]

        # the goal's outcome status says whether a solve is pending; it travels on
        # /diagnostics, the result on the action's service: either may arrive first
        self.probe.spin_until(lambda: any('learned_optimum' in v for v in values()), 5.0)
        if not any(v.get('learned_optimum') == 'pending' for v in values()):
            self.say('end', 'the planner reports no learned model')
            return None
        self.say('end', "solving the learned model's optimum from the start")
        if not self.probe.spin_until(lambda: any('learned_t_f' in v for v in values()), timeout):
            self.say('end', f"no learned model's optimum within {timeout:.0f} s")
            return None
        found = [float(v['learned_t_f']) for v in values() if 'learned_t_f' in v]
        if not math.isfinite(found[-1]):
            self.say('end', "the learned model's optimum: none found")
            return None
        return found[-1]
