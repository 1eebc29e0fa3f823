"""
``pid_node``: tracks the planned pitch profile and commands the stern plane.

* subscribes ``auv/plan/path`` and ``auv/plan/fin_schedule`` (latched, from planner_node):
  theta_d(t) is interpolated from the path's stamped poses, the schedule gives the bang-bang fin
  for the feed-forward modes (used when its stamp matches the path's);
* subscribes ``auv/odom`` (the measured pitch and pitch rate, filtered together with
  ``pitch_filter_tau``); a message with a non-finite pitch is ignored, a non-finite rate unused;
* publishes ``auv/fin_cmd`` (``std_msgs/Float64``, rad) at ``control_rate`` Hz of ROS time
  (simulated time with ``use_sim_time:=true``);
* publishes its state on ``/diagnostics`` once a second (wall clock), on every change and
  whenever it takes a path or a fin schedule (``plan_stamp``, ``schedule_stamp``: s).
* a managed (lifecycle) node: configure builds the controller and subscribes, activate starts
  commanding the fin, deactivate commands the idle fin once and stops, cleanup undoes configure;
  the standard ``lifecycle_msgs`` services (``pid_node/change_state``, ``get_state``, ...) drive
  it.  With ``autostart`` (the default) it configures and activates itself at start-up.
* an empty path (no poses) on ``auv/plan/path`` withdraws the plan (planner_node's cancel): the
  idle fin is commanded at once.

Modes (parameter ``mode``): ``pid`` (the paper), ``feedforward`` (the schedule alone),
``feedforward_pid`` (schedule plus PID).  The fin is ``idle_fin_deg`` (0) before any plan, after
the plan ends or the vehicle surfaces, and while odometry is older than ``odom_timeout`` (the
failsafe, reported on /diagnostics; tracking resumes when odometry does).  A new plan replaces
the current one without resetting the controller (no integrator jump).  Gains, mode, rate and
limits can be changed at run time.  See :mod:`auv_bangbang.control.pid` for the sign convention.
"""

from __future__ import annotations

import math
import threading

from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from .common import (
    AUTOSTART,
    autostart,
    diagnostic_array,
    OK,
    Param,
    ParameterSet,
    run_node,
    transition,
    WARN,
)
from .convert import LATCHED, path_profile, pitch_of, pose_is_finite, schedule_of, seconds
from ..control.pid import MODES
from ..control.tracking import PitchTracker, TrackerSettings
from ..guidance.presets import controller_preset, DEFAULT_GUIDANCE, GUIDANCE


GAIN_LIMIT = 1e5


def _preset(name: str):
    """Return a ``default_from``: the chosen guidance's controller value of ``name``."""
    return lambda values: controller_preset(values['guidance']).parameters()[name]


PID_PARAMS = (
    Param(
        'guidance',
        DEFAULT_GUIDANCE,
        "The guidance flown (planner_node's): the controller below defaults to its own "
        "(closed_loop: feedforward_pid, kp -3; open_loop: pid with the paper plan's tuned "
        'gains).',
        choices=GUIDANCE,
        read_only=True,
    ),
    Param(
        'mode',
        'pid',
        'Controller: pid (the paper), feedforward (planned fin schedule), '
        'feedforward_pid (schedule plus PID).',
        choices=MODES,
        default_from=_preset('mode'),
    ),
    Param(
        'kp',
        0.0,
        'Proportional gain (rad of fin per rad of pitch error; negative: a '
        'positive fin pitches the nose down).',
        -GAIN_LIMIT,
        GAIN_LIMIT,
        default_from=_preset('kp'),
    ),
    Param('ki', 0.0, 'Integral gain (1/s).', -GAIN_LIMIT, GAIN_LIMIT, default_from=_preset('ki')),
    Param(
        'kd',
        0.0,
        'Derivative gain on the measured pitch (s).',
        -GAIN_LIMIT,
        GAIN_LIMIT,
        default_from=_preset('kd'),
    ),
    Param(
        'reference_rate',
        True,
        "Add kd times the plan's pitch rate to the derivative on the "
        'measurement (derivative of the error for a smooth plan; no standing error, no kick on '
        'a replan).',
        default_from=_preset('reference_rate'),
    ),
    Param(
        'derivative_tau',
        0.0,
        'Low-pass time constant of the derivative (s); 0 = unfiltered.',
        0.0,
        10.0,
    ),
    Param(
        'pitch_filter_tau',
        0.0,
        "Time constant (s) of the complementary pitch filter: the odometry's pitch rate "
        'integrated and pulled towards its pitch over this time (quieter than the measured '
        'pitch, no lag); 0 = the measured pitch.',
        0.0,
        60.0,
        default_from=_preset('pitch_filter_tau'),
    ),
    Param('fin_limit_deg', 7.0, 'Fin command limit (deg).', 0.5, 45.0),
    Param(
        'idle_fin_deg',
        0.0,
        'Fin before a plan, after it ends and on the failsafe (deg).',
        -45.0,
        45.0,
    ),
    Param('control_rate', 20.0, 'Fin command rate (Hz of ROS time).', 1.0, 500.0),
    Param(
        'average_feedforward',
        True,
        "Feed forward the fin schedule's mean over the next 1/control_rate s (a switch inside "
        'a period gets its impulse), instead of its value at the command instant (every switch '
        'up to one period late).',
    ),
    Param(
        'control_on_odometry',
        False,
        'Command the fin on every odometry message, at its stamp, instead of '
        "on the timer (which then runs only the failsafe): with sim_node's lockstep the loop "
        'has no '
        'transport delay and repeats exactly.',
    ),
    Param(
        'odom_timeout',
        0.5,
        'Odometry older than this (s of ROS time) triggers the failsafe.',
        0.01,
        60.0,
    ),
    Param(
        'surface_depth',
        0.0,
        'Depth (m) at or above which the vehicle counts as surfaced.',
        -10.0,
        10.0,
    ),
    AUTOSTART,
)
#: The parameters that configure the tracker (the rest configure the node).
TRACKER_FIELDS = (
    'mode',
    'kp',
    'ki',
    'kd',
    'reference_rate',
    'derivative_tau',
    'pitch_filter_tau',
    'fin_limit_deg',
    'idle_fin_deg',
    'control_rate',
    'average_feedforward',
    'odom_timeout',
    'surface_depth',
)


class PidNode(LifecycleNode):
    """Host a :class:`~auv_bangbang.control.tracking.PitchTracker`: plans, odometry in, fin out."""

    def __init__(self):
        super().__init__('pid_node')
        self.params = ParameterSet(self, PID_PARAMS, check=self._check, on_change=self._on_change)
        self.lock = threading.Lock()
        self.tracker = None  # built by configure
        self.active = False
        self.timer = None
        self.entities = []  # what configure made and cleanup destroys
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_timer(
            1.0, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )
        autostart(self)

    # ---- lifecycle ------------------------------------------------------------------------
    @transition
    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.tracker = PitchTracker(self._settings(self.params.values))
        self.fin_pub = self.create_lifecycle_publisher(Float64, 'auv/fin_cmd', 10)
        self.entities = [
            self.create_subscription(Path, 'auv/plan/path', self._on_path, LATCHED),
            self.create_subscription(
                JointTrajectory, 'auv/plan/fin_schedule', self._on_schedule, LATCHED
            ),
            self.create_subscription(Odometry, 'auv/odom', self._on_odom, 10),
        ]
        self._start_timer()
        p = self.params.values
        self.get_logger().info(
            f'configured: mode {p["mode"]}, gains kp {p["kp"]:g} ki {p["ki"]:g} kd {p["kd"]:g}, '
            f'{p["control_rate"]:g} Hz'
        )
        return TransitionCallbackReturn.SUCCESS

    @transition
    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.active = True
        self.get_logger().info('active: commanding the fin')
        return super().on_activate(state)

    @transition
    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        with self.lock:
            self.active = False
            self.fin_pub.publish(Float64(data=self.tracker.idle_fin))  # the last command: idle
        self.get_logger().info('inactive: idle fin commanded, no more commands')
        return super().on_deactivate(state)

    @transition
    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        for subscription in self.entities:
            self.destroy_subscription(subscription)
        self.entities = []
        if self.timer is not None:
            self.destroy_timer(self.timer)
            self.timer = None
        self.destroy_lifecycle_publisher(self.fin_pub)
        self.tracker = None
        return TransitionCallbackReturn.SUCCESS

    @transition
    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        if self.active:
            self.on_deactivate(state)
        if self.tracker is not None:
            self.on_cleanup(state)
        return TransitionCallbackReturn.SUCCESS

    # ---- parameters -----------------------------------------------------------------------
    @staticmethod
    def _settings(values) -> TrackerSettings:
        return TrackerSettings(**{k: values[k] for k in TRACKER_FIELDS})

    @classmethod
    def _check(cls, values):
        cls._settings(values)

    def _on_change(self, names):
        if self.tracker is None:
            return  # configure reads them
        with self.lock:
            self.tracker.configure(self._settings(self.params.values))
        if 'control_rate' in names:
            self._start_timer()
        self.get_logger().info(f'parameters changed: {sorted(names)}')

    def _start_timer(self):
        if self.timer is not None:
            self.destroy_timer(self.timer)
        self.timer = self.create_timer(1.0 / self.params['control_rate'], self._tick)

    # ---- inputs ---------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_path(self, msg: Path):
        if not msg.poses:
            with self.lock:
                self.tracker.withdraw()
            self.get_logger().info('plan withdrawn: idle fin')
            if self.active:
                self._control(self._now())  # the idle fin now, not at the next tick
            return
        if len(msg.poses) < 2 or not all(pose_is_finite(p.pose) for p in msg.poses):
            self.get_logger().warn('ignoring a plan with fewer than two poses or non-finite poses')
            return
        times, pitch, _ = path_profile(msg)
        try:
            with self.lock:
                replacing = self.tracker.set_plan(seconds(msg.header.stamp), times, pitch)
        except ValueError as exc:
            self.get_logger().warn(f'ignoring a plan: {exc}')
            return
        self.get_logger().info(
            f'{"new" if replacing else "plan"}: {len(times)} poses, t_f {times[-1]:.3f} s, '
            f'starting at t = {seconds(msg.header.stamp):.3f} s'
        )
        self._publish_diagnostics()  # (a client can tell the plan has been taken)

    def _on_schedule(self, msg: JointTrajectory):
        try:
            times, fins = schedule_of(msg)
            with self.lock:
                self.tracker.set_schedule(seconds(msg.header.stamp), times, fins)
        except (ValueError, IndexError) as exc:
            self.get_logger().warn(f'ignoring fin schedule: {exc}')
            return
        self._publish_diagnostics()

    def _on_odom(self, msg: Odometry):
        pose = msg.pose.pose
        if not pose_is_finite(pose):
            self.get_logger().warn(
                'ignoring odometry with a non-finite pose', throttle_duration_sec=2.0
            )
            return
        stamp = seconds(msg.header.stamp)
        with self.lock:
            # age from the message's own stamp (simulated time); unstamped: from its arrival
            rate = msg.twist.twist.angular.y  # the pitch rate in the depth plane (rad/s)
            self.tracker.measured(
                stamp if stamp > 0 else self._now(),
                pitch_of(pose.orientation),
                pose.position.z,
                rate if math.isfinite(rate) else None,
            )
            answer = self.params['control_on_odometry'] and self.tracker.wants_command()
        if answer:
            self._control(self.tracker.odom_time)  # at the odometry's own instant

    # ---- control --------------------------------------------------------------------------
    def _tick(self):
        now = self._now()
        odom_time = self.tracker.odom_time
        if (
            self.params['control_on_odometry']
            and odom_time is not None
            and now - odom_time <= self.params['odom_timeout']
        ):
            return  # the odometry drives the loop; the timer keeps only the failsafe
        self._control(now)

    def _control(self, now: float):
        if not self.active:
            return
        with self.lock:
            before = self.tracker.state
            fin = self.tracker.control(now)
            state = self.tracker.state
        self.fin_pub.publish(Float64(data=float(fin)))
        if state != before:
            if state.startswith('failsafe'):  # rclpy wants one severity per call site
                self.get_logger().warn(f'{before} -> {state}')
            else:
                self.get_logger().info(f'{before} -> {state}')
            self._publish_diagnostics()

    def _publish_diagnostics(self):
        p = self.params.values
        tracker = self.tracker
        if tracker is None or not self.active:
            lifecycle = 'inactive' if tracker is not None else 'unconfigured'
            self.diag_pub.publish(
                diagnostic_array(
                    self.get_clock().now().to_msg(),
                    'auv_bangbang: pid_node',
                    OK,
                    lifecycle,
                    {'state': lifecycle, 'mode': p['mode']},
                )
            )
            return
        level = WARN if tracker.state.startswith('failsafe') else OK
        values = {
            'state': tracker.state,
            'mode': p['mode'],
            'kp': p['kp'],
            'ki': p['ki'],
            'kd': p['kd'],
            'error_deg': math.degrees(tracker.error),
            'fin_deg': math.degrees(tracker.fin),
            'integral': tracker.pid.integral,
        }
        # stamps to the nanosecond (s, as text): a client matches them with its plan's
        if tracker.plan is not None:
            values.update(plan_stamp=f'{tracker.plan[0]:.9f}', plan_t_f=float(tracker.plan[1][-1]))
        if tracker.schedule is not None:
            values['schedule_stamp'] = f'{tracker.schedule[0]:.9f}'
        self.diag_pub.publish(
            diagnostic_array(
                self.get_clock().now().to_msg(),
                'auv_bangbang: pid_node',
                level,
                tracker.state,
                values,
            )
        )


def main(args=None) -> int:
    return run_node(PidNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
