"""
The end-to-end surfacing mission, the ROS way: three node processes, a plan, PID tracking.

:class:`Mission` starts ``sim_node`` (paused at the start state), ``planner_node`` and
``pid_node`` as separate processes on a private ROS domain with localhost discovery and
simulated time, records the topics it needs through a :class:`~auv_bangbang.ros.probe.RosProbe`,
and offers the mission's steps (plan or surface, tune, go, wait, stop) so tests can add their
own between them (replanning, killing the planner).  :func:`~auv_bangbang.tools.demo.run_demo`
is the ``auv-bangbang demo`` command; :class:`~auv_bangbang.tools.summary.MissionSummary` the
figures.
"""

from __future__ import annotations

from contextlib import ExitStack
import math
import time
from typing import Callable, Optional

import numpy as np

from .mission_goal import MissionError, STAGE_TIMEOUT, SurfaceGoalSteps
from ..guidance.presets import controller_preset, DEFAULT_GUIDANCE, GUIDANCE
from ..ros.launch_file import read_launch
from ..ros.launcher import clean_shared_memory, NodeProcess, share_dir


def launch_file_path():
    """Return the mission's launch file (installed, or in the source tree)."""
    return share_dir() / 'launch' / 'surfacing.launch.xml'


__all__ = ['Mission', 'MissionError', 'launch_file_path']


class Mission(SurfaceGoalSteps):
    """
    The three nodes and a recording client on one private domain.

    ``model``, ``depth`` (m) and ``rtf`` (real-time factor) configure the run; ``guidance`` is
    the launch file's argument (the planner's and the controller's preset,
    :mod:`auv_bangbang.guidance.presets`); ``mode`` is the pid_node mode (``auto``: chosen by
    :meth:`tune`; None: the guidance's own); ``log_dir`` receives each node's log;

    ``progress`` (a callable taking one line) reports stages.  ``sim_parameters``,
    ``planner_parameters`` and ``pid_parameters`` add to (and override) the nodes' parameters, e.g.
    ``truth_constants`` and ``odom_noise`` for sim_node, ``replan_period`` for planner_node, gains
    for pid_node. ``record``: an MCAP file to which every topic the mission sees is written
    (:mod:`auv_bangbang.ros.recording`).
    """

    def __init__(
        self,
        model: str = 'paper',
        depth: float = 50.0,
        rtf: float = 10.0,
        mode: Optional[str] = None,
        log_dir: Optional[str] = None,
        progress: Optional[Callable[[str], None]] = None,
        domain: Optional[int] = None,
        sim_parameters: Optional[dict] = None,
        pid_parameters: Optional[dict] = None,
        record: Optional[str] = None,
        planner_parameters: Optional[dict] = None,
        guidance: str = DEFAULT_GUIDANCE,
    ):
        if guidance not in GUIDANCE:
            raise ValueError(f'guidance must be one of {list(GUIDANCE)}, got {guidance!r}')
        if not (math.isfinite(depth) and depth > 0):
            raise ValueError(f'depth must be a positive number of metres, got {depth}')
        if not (math.isfinite(rtf) and 0.1 <= rtf <= 100):
            raise ValueError(f'the real-time factor must be in [0.1, 100], got {rtf}')
        self.model, self.depth, self.rtf = model, float(depth), float(rtf)
        self.guidance = guidance
        self.mode = controller_preset(guidance).mode if mode is None else mode
        self.log_dir = log_dir
        self.progress = progress or (lambda line: None)
        self.fixed_domain = domain
        self.record_path = record
        self.recorder = None
        self.extra = {
            'sim_node': dict(sim_parameters or {}),
            'pid_node': dict(pid_parameters or {}),
            'planner_node': dict(planner_parameters or {}),
        }
        # the nodes are those of the launch file a user runs with `ros2 launch`
        self.launch_nodes = {
            node.name: node
            for node in read_launch(launch_file_path(), {'model': model, 'guidance': guidance})
        }
        for name in ('sim_node', 'planner_node', 'pid_node'):
            node = self.launch_nodes.get(name)
            if node is None or node.executable != name or node.pkg != 'auv_bangbang':
                raise MissionError(
                    f"{launch_file_path()} must start auv_bangbang's {name} under its own name"
                )
        self.started_wall = time.monotonic()
        self.stack = ExitStack()
        self.nodes: dict[str, NodeProcess] = {}
        self.probe = None
        self.plan_path = None
        self.plan_stamp = None
        self.planner_values = {}
        self.gains = None
        self.goal = None  # the Surface goal in flight (its handle), its feedback and result
        self.feedback = []
        self.action_result = None
        self.learned_t_f = None  # s, the learned model's optimum from the start (Surface goal)
        self.active_mode = 'pid' if self.mode == 'auto' else self.mode

    # ---- processes ----------------------------------------------------------------------
    def say(self, stage: str, text: str = '') -> None:
        self.progress(f'[{time.monotonic() - self.started_wall:6.1f} s] {stage:<9} {text}')

    def _parameters(self, name: str) -> dict:
        """Return the mission's parameters on top of the launch file's (the demo's loop, start)."""
        common = {'start_depth': self.depth}
        if name == 'sim_node':
            own = {**common, 'real_time_factor': self.rtf, 'start_paused': True, 'lockstep': True}
        elif name == 'planner_node':
            own = common
        else:
            own = {
                'mode': 'pid' if self.mode == 'auto' else self.mode,
                'control_on_odometry': True,
            }
        return {**own, **self.extra[name]}

    def start_node(self, name: str) -> NodeProcess:
        launched = self.launch_nodes[name]
        node = NodeProcess(
            name,
            self.domain,
            launched.params_files,
            {**launched.parameters, **self._parameters(name)},
            log_dir=self.log_dir,
        ).start()
        self.nodes[name] = node
        return node

    def __enter__(self):
        from ..ros.probe import RosProbe

        if self.fixed_domain is None:
            from domain_coordinator import domain_id

            self.domain = self.stack.enter_context(domain_id())
        else:
            self.domain = self.fixed_domain
        self.say(
            'start',
            f'ROS_DOMAIN_ID {self.domain}, model {self.model}, {self.depth:g} m, '
            f'guidance {self.guidance}, real-time factor {self.rtf:g}, pid mode {self.mode}',
        )
        for name in ('sim_node', 'planner_node', 'pid_node'):
            self.start_node(name)
        self.stack.callback(self.stop)
        self.probe = RosProbe(self.domain, name='auv_mission')
        self.stack.callback(self.probe.close)
        if self.record_path:
            from ..ros.recording import McapRecorder

            self.recorder = McapRecorder(self.record_path)
            self.stack.callback(self.recorder.close)
        self._record()
        self._wait_ready()
        return self

    def __exit__(self, *exc):
        self.stack.close()

    def _record(self):
        """Subscribe to the mission's topics (with a recorder: every topic the nodes use)."""
        from diagnostic_msgs.msg import DiagnosticArray
        from nav_msgs.msg import Odometry, Path
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64, Float64MultiArray
        from trajectory_msgs.msg import JointTrajectory

        from ..ros.probe import LATCHED

        topics = [
            ('/auv/state', Float64MultiArray, 10),
            ('/diagnostics', DiagnosticArray, 10),
            ('/auv/plan/path', Path, LATCHED),
            ('/auv/plan/fin_schedule', JointTrajectory, LATCHED),
        ]
        if self.recorder is not None:
            topics += [
                ('/auv/odom', Odometry, 10),
                ('/auv/fin_cmd', Float64, 10),
                ('/auv/joint_states', JointState, 10),
                ('/clock', Clock, 10),
            ]
        for topic, msg_type, qos in topics:
            write = (
                None
                if self.recorder is None
                else (lambda msg, t=topic: self.recorder.write(t, msg))
            )
            self.probe.subscribe(topic, msg_type, qos, callback=write)
        records = self.probe.records
        self.states, self.diagnostics = records['/auv/state'], records['/diagnostics']
        self.paths, self.schedules = records['/auv/plan/path'], records['/auv/plan/fin_schedule']

    def _wait_ready(self):
        from nav_msgs.srv import GetPlan

        probe = self.probe
        checks = [
            ('sim_node', lambda: len(self.states) > 0),
            ('planner_node', lambda: probe.wait_for_service(GetPlan, '/auv/plan_surfacing', 0.05)),
            (
                'pid_node',
                lambda: (
                    probe.node.count_subscribers('/auv/plan/path') > 0
                    and probe.node.count_publishers('/auv/fin_cmd') > 0
                ),
            ),
        ]
        for name, ready in checks:
            node = self.nodes[name]
            if (
                not probe.spin_until(lambda: ready() or not node.running, STAGE_TIMEOUT)
                or not node.running
            ):
                raise MissionError(
                    f'{name} did not start (exit code {node.returncode}):\n{node.log()}'
                )
            self.say('ready', name)

    def stop(self) -> None:
        """Stop every node (SIGINT, then harder) and clean shared memory."""
        for node in self.nodes.values():
            node.stop()
        clean_shared_memory()

    # ---- steps --------------------------------------------------------------------------
    def sim_status(self, prefix: str):
        return [
            s
            for m in self.diagnostics
            for s in m.status
            if 'sim_node' in s.name and s.message.startswith(prefix)
        ]

    def last_state(self):
        return self.states[-1].data if self.states else None

    def plan(self, timeout: float = STAGE_TIMEOUT):
        """Ask the planner for a plan from the live state; returns the Path (raises on failure)."""
        from nav_msgs.srv import GetPlan

        from ..ros.convert import path_profile, seconds

        self.say('plan', 'calling /auv/plan_surfacing (start: live odometry)')
        before = len(self.diagnostics)
        path = self.probe.call(
            GetPlan,
            '/auv/plan_surfacing',
            GetPlan.Request(),
            timeout=timeout,
            wait_service=timeout,
        ).plan
        self.probe.spin_until(lambda: self._planner_status(before), 5.0)
        status = self._planner_status(before)
        if not path.poses:
            reason = status[-1].message if status else 'no reason published'
            raise MissionError(f'the planner returned no plan: {reason}')
        self.planner_values = {kv.key: kv.value for kv in status[-1].values} if status else {}
        self.plan_path, self.plan_stamp = path, seconds(path.header.stamp)
        times, _, _ = path_profile(path)
        self.say(
            'plan',
            f't_f {times[-1]:.3f} s, switches at {self.planner_values.get("switch_times", "?")} '
            's, '
            f'solved in {float(self.planner_values.get("solve_time", "nan")):.2f} s',
        )
        return path

    @property
    def planned_t_f(self) -> float:
        from ..ros.convert import seconds

        return seconds(self.plan_path.poses[-1].header.stamp) - self.plan_stamp

    def planned_switch_times(self) -> list:
        """
        Return the switch times (s from the plan's start) of the current plan's fin schedule.

        A hold arc's dense steps (each at most ``HOLD_FIN_STEP``) count as one arc: a switch is
        a step that begins or ends a run of them, or any step between longer ones.
        """
        from ..ros.convert import schedule_of, seconds
        from ..vehicle.dynamics import HOLD_FIN_STEP

        for msg in reversed(self.schedules):
            if abs(seconds(msg.header.stamp) - self.plan_stamp) < 1e-6:
                times = schedule_of(msg)[0]
                dense = np.diff(times) <= HOLD_FIN_STEP + 1e-9  # step k: times[k] to [k+1]
                return [
                    float(times[k])
                    for k in range(1, times.size)
                    if not (dense[k - 1] and k < dense.size and dense[k])
                ]
        return []

    def _pid_tracks_plan(self, on_odometry: bool) -> bool:
        """
        Whether pid_node's latest status holds the current plan's path and schedule.

        ``on_odometry`` (its ``control_on_odometry``): also whether it is tracking, i.e. has
        answered an odometry with the plan's fin (a timer-driven pid_node answers once
        simulated time runs).
        """
        if self.plan_stamp is None:
            return False
        for message in reversed(self.diagnostics):
            for status in message.status:
                if status.name == 'auv_bangbang: pid_node':
                    values = {kv.key: kv.value for kv in status.values}
                    answered = status.message == 'tracking' or not on_odometry
                    return answered and all(
                        abs(float(values.get(key, 'nan')) - self.plan_stamp) < 1e-6
                        for key in ('plan_stamp', 'schedule_stamp')
                    )
        return False

    def _planner_status(self, since: int):
        return self._status(since, '')

    def _status(self, since: int, part: str):
        """Return planner_node's statuses since ``since`` (``part``: e.g. 'surface')."""
        name = 'auv_bangbang: planner_node' + (f' {part}' if part else '')
        return [s for m in self.diagnostics[since:] for s in m.status if s.name == name]

    def tune(self, seed: int = 0):
        """Tune the PID on the current plan (IPSO-SQP, ISE) and set the gains on pid_node."""
        from ..control.pid_tuning import choose_controller
        from ..ros.convert import plan_reference, seconds
        from ..vehicle.models import make_model

        if not self.probe.spin_until(
            lambda: any(
                abs(seconds(m.header.stamp) - self.plan_stamp) < 1e-6 for m in self.schedules
            ),
            5.0,
        ):
            raise MissionError("the plan's fin schedule did not arrive")
        schedule = next(
            m
            for m in reversed(self.schedules)
            if abs(seconds(m.header.stamp) - self.plan_stamp) < 1e-6
        )
        start = np.array(self.last_state()[1:7])
        reference = plan_reference(self.plan_path, schedule)
        started = time.perf_counter()
        # "auto": both controllers, with and without the plan's pitch rate in the derivative.
        # lockstep and control_on_odometry close the loop without delay: tune for that loop
        modes = ('pid', 'feedforward_pid') if self.mode == 'auto' else (self.mode,)
        tuned = choose_controller(
            make_model(self.model),
            reference,
            start=start,
            modes=modes,
            seed=seed,
            control_period=1.0 / 20.0,
            delayed=False,
            actuator=self.fin_actuator(),
        )
        mode = tuned.mode
        self.active_mode = mode
        self.gains = dict(
            tuned.gains,
            mode=mode,
            reference_rate=tuned.reference_rate,
            ise=tuned.ise,
            tune_time=time.perf_counter() - started,
        )
        results = self.probe.set_parameters(
            'pid_node',
            {
                **{k: tuned.gains[k] for k in ('kp', 'ki', 'kd')},
                'reference_rate': tuned.reference_rate,
                'mode': mode,
            },
        )
        if not all(r.successful for r in results):
            raise MissionError(f'pid_node refused the tuned gains: {[r.reason for r in results]}')
        self.say(
            'tune',
            f'{mode}: kp {tuned.gains["kp"]:.2f} ki {tuned.gains["ki"]:.2f} kd '
            f'{tuned.gains["kd"]:.2f}, '
            f'reference rate {"on" if tuned.reference_rate else "off"}, '
            f'ISE {tuned.ise:.3g} rad^2 s ({self.gains["tune_time"]:.1f} s)',
        )
        return tuned

    def go(self, timeout: float = 10.0) -> None:
        """
        Unfreeze the simulated clock: the vehicle starts and the PID tracks.

        First waits (up to ``timeout`` s) until pid_node reports both halves of the current
        plan and, answering odometry, tracking them: it has then answered the paused
        simulator's odometry with the plan's fin, so the lockstep vehicle never starts on an
        idle fin however loaded the machine.
        """
        from std_srvs.srv import SetBool

        on_odometry = bool(self._parameters('pid_node').get('control_on_odometry'))
        if not self.probe.spin_until(lambda: self._pid_tracks_plan(on_odometry), timeout):
            raise MissionError(f'pid_node did not take up the plan within {timeout:g} s')
        if not self.probe.call(SetBool, '/auv/sim/pause', SetBool.Request(data=False)).success:
            raise MissionError('sim_node did not resume')
        self.say('go', 'simulated time running')

    def wait_surfaced(
        self, sim_timeout: float, on_progress: Optional[Callable[[], None]] = None
    ) -> bool:
        """Spin until the vehicle surfaces, diverges, or ``sim_timeout`` simulated seconds pass."""
        t_start = self.last_state()[0]
        next_report = time.monotonic()
        wall_limit = time.monotonic() + sim_timeout / self.rtf * 3 + 30

        def done():
            nonlocal next_report
            if on_progress is not None:
                on_progress()
            state = self.last_state()
            if time.monotonic() >= next_report:
                next_report += 1.0
                self.say(
                    'track',
                    f'sim t = {state[0] - (self.plan_stamp or 0):6.2f} s  depth {state[6]:7.2f} '
                    'm  '
                    f'pitch {math.degrees(state[4]):6.2f} deg  fin {math.degrees(state[7]):5.2f} '
                    'deg',
                )
            return (
                self.sim_status('surfaced')
                or self.sim_status('diverged')
                or state[0] - t_start > sim_timeout
                or time.monotonic() > wall_limit
            )

        self.probe.spin_until(done, sim_timeout / self.rtf * 3 + 60)
        surfaced = bool(self.sim_status('surfaced'))
        self.say(
            'end',
            'surfaced' if surfaced else ('diverged' if self.sim_status('diverged') else 'timeout'),
        )
        self.probe.spin_for(0.3)
        return surfaced

    def fin_actuator(self):
        """Return the simulated vehicle's fin servo (the model's, or the sim parameters')."""
        from ..vehicle.actuator import fin_actuator

        sim = self.extra['sim_node']
        rate = sim.get('fin_rate_limit_deg_s')
        return fin_actuator(
            self.model,
            sim.get('fin_time_constant'),
            None if rate is None or rate < 0 else math.radians(rate),
        )

    # ---- results ------------------------------------------------------------------------
    def vehicle_optimum(self, target_pitch_deg: float = 10.0) -> Optional[dict]:
        """
        Return the simulated vehicle's own optimum from the mission's start, or None.

        Planned on the vehicle (``sim_node``'s ``truth_model``, ``truth_constants`` and
        ``current``) from its true state at the first plan's stamp, the full fin, at the
        reachable pitch nearest the target within 2 deg
        (:func:`~auv_bangbang.guidance.offline.vehicle_optimum`): the time the mission's
        surfacing and the learned model's optimum are measured against.  Returns ``t_f`` (s)
        and ``pitch_deg``.
        """
        from ..guidance.offline import MissionSetup, vehicle_optimum

        start = [m.data[1:7] for m in self.states if m.data[0] >= (self.plan_stamp or 0) - 1e-9]
        if self.plan_stamp is None or not start:
            return None
        sim = self.extra['sim_node']
        family = sim.get('truth_model') or None
        bound = float(self.planner_values.get('max_pitch_deg', 0.0))
        try:
            setup = MissionSetup(
                model=self.model,
                depth=self.depth,
                target_pitch_deg=target_pitch_deg,
                truth_model=None if family == self.model else family,
                truth_constants=tuple(sim.get('truth_constants', ())),
                current=tuple(sim.get('current', (0.0, 0.0))),
                max_pitch_deg=bound if family in (None, self.model) else None,
            )
            plan = vehicle_optimum(setup, start[0], 2.0)
        except Exception as exc:  # noqa: BLE001 - a figure of the summary, not the mission
            self.say('end', f"no vehicle's optimum: {exc!r}")
            return None
        if not plan['success']:
            return None
        return {'t_f': float(plan['t_f']), 'pitch_deg': float(plan['pitch_deg'])}

    def summary(self, target_pitch_deg: float = 10.0):
        """Return the mission's :class:`~auv_bangbang.tools.summary.MissionSummary`."""
        from .summary import MissionSummary

        return MissionSummary.from_mission(self, target_pitch_deg)
