"""
Awaiting a solver worker from an rclpy coroutine, the executor serving other callbacks meanwhile.

:class:`AwaitsWorker` is a mixin for a node with ``worker`` (a
:class:`~auv_bangbang.guidance.planning.PlanWorker`), ``io_group`` (the callback group of its
wake-up timers) and ``params['time_budget']``.
"""

from __future__ import annotations

from rclpy.clock import Clock, ClockType
from rclpy.task import Future


__all__ = ['AwaitsWorker']


class AwaitsWorker:
    """Coroutine helpers: wake futures, wall-clock waits and sleeps, a solve in the worker."""

    def wake_future(self) -> Future:
        """Return a Future whose completion, from any thread, wakes the executor's spin."""
        future = Future(executor=self.executor)
        future.add_done_callback(lambda _: None)  # (done callbacks are executor tasks)
        return future

    async def wait(self, done: Future, seconds: float):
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

    async def sleep(self, seconds: float):
        """Let the executor serve other callbacks for ``seconds`` (wall clock)."""
        await self.wait(self.wake_future(), seconds)

    async def solve(self, job) -> dict:
        """Solve ``job`` in the worker; RuntimeError (and a fresh worker) on failure or timeout."""
        timeout = self.params['time_budget'] + 30.0
        job_future = self.worker.submit(job)
        done = self.wake_future()
        job_future.add_done_callback(lambda _: done.set_result(None))
        await self.wait(done, timeout)
        if not job_future.done():
            self.worker.restart()
            raise RuntimeError(f'solver worker failed: no answer within {timeout:g} s')
        try:
            return job_future.result()
        except Exception as exc:  # noqa: BLE001 - broken pool, pickling: restart, report
            self.worker.restart()
            raise RuntimeError(f'solver worker failed: {exc!r}') from None
