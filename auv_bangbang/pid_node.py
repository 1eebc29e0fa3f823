"""``pid_node``: tracks the planned pitch profile and commands the stern plane.

* subscribes ``auv/plan/path`` and ``auv/plan/fin_schedule`` (latched, from planner_node):
  theta_d(t) is interpolated from the path's stamped poses, the schedule gives the bang-bang fin
  for the feed-forward modes (used when its stamp matches the path's);
* subscribes ``auv/odom`` (the measured pitch); a message with a non-finite pitch is ignored;
* publishes ``auv/fin_cmd`` (``std_msgs/Float64``, rad) at ``control_rate`` Hz of ROS time
  (simulated time with ``use_sim_time:=true``);
* publishes its state on ``/diagnostics`` once a second (wall clock) and on every change.

Modes (parameter ``mode``): ``pid`` (the paper), ``feedforward`` (the schedule alone),
``feedforward_pid`` (schedule plus PID).  The fin is ``idle_fin_deg`` (0) before any plan, after
the plan ends or the vehicle surfaces, and while odometry is older than ``odom_timeout`` (the
failsafe, reported on /diagnostics; tracking resumes when odometry does).  A new plan replaces
the current one without resetting the controller (no integrator jump).  Gains, mode, rate and
limits can be changed at run time.  See :mod:`auv_bangbang.pid` for the sign convention.
"""

from __future__ import annotations

import math
import threading

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry, Path
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from std_msgs.msg import Float64
from trajectory_msgs.msg import JointTrajectory

from .pid import MODES, PAPER_GAINS, PitchPID
from .ros_common import OK, WARN, Param, ParameterSet, diagnostic_array, run_node
from .ros_convert import LATCHED, path_profile, pitch_of, pose_is_finite, schedule_of, seconds

GAIN_LIMIT = 1e5

PID_PARAMS = (
    Param("mode", "pid", "Controller: pid (the paper), feedforward (planned fin schedule), "
          "feedforward_pid (schedule plus PID).", choices=MODES),
    Param("kp", PAPER_GAINS[0], "Proportional gain (rad of fin per rad of pitch error; negative: a "
          "positive fin pitches the nose down).", -GAIN_LIMIT, GAIN_LIMIT),
    Param("ki", PAPER_GAINS[1], "Integral gain (1/s).", -GAIN_LIMIT, GAIN_LIMIT),
    Param("kd", PAPER_GAINS[2], "Derivative gain on the measured pitch (s).", -GAIN_LIMIT, GAIN_LIMIT),
    Param("reference_rate", True, "Add kd times the plan's pitch rate to the derivative on the "
          "measurement (derivative of the error for a smooth plan; no standing error, no kick on a replan)."),
    Param("derivative_tau", 0.0, "Low-pass time constant of the derivative (s); 0 = unfiltered.", 0.0, 10.0),
    Param("fin_limit_deg", 7.0, "Fin command limit (deg).", 0.5, 45.0),
    Param("idle_fin_deg", 0.0, "Fin before a plan, after it ends and on the failsafe (deg).", -45.0, 45.0),
    Param("control_rate", 20.0, "Fin command rate (Hz of ROS time).", 1.0, 500.0),
    Param("control_on_odometry", False, "Command the fin on every odometry message, at its stamp, instead of "
          "on the timer (which then runs only the failsafe): with sim_node's lockstep the loop has no "
          "transport delay and repeats exactly."),
    Param("odom_timeout", 0.5, "Odometry older than this (s of ROS time) triggers the failsafe.", 0.01, 60.0),
    Param("surface_depth", 0.0, "Depth (m) at or above which the vehicle counts as surfaced.", -10.0, 10.0),
)


class PidNode(Node):
    """Pitch-profile tracking PID with feed-forward modes and an odometry failsafe."""

    def __init__(self):
        super().__init__("pid_node")
        self.params = ParameterSet(self, PID_PARAMS, check=self._check, on_change=self._on_change)
        self.lock = threading.Lock()
        self.pid = PitchPID(0.0, 0.0, 0.0, 1.0)
        self._apply_gains()
        self.plan = None          # (stamp s, times s, pitch rad, pitch rate rad/s)
        self.schedule = None      # (stamp s, start times s, fins rad)
        self.complete = None      # the latest (plan, schedule) pair with matching stamps
        self.theta = None         # last valid measured pitch (rad)
        self.depth = None
        self.odom_time = None     # ROS time (s) of the last valid odometry
        self.last_tick = None
        self.state = "waiting for a plan"
        self.error = float("nan")
        self.fin = self.idle_fin
        self.fin_pub = self.create_publisher(Float64, "auv/fin_cmd", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(Path, "auv/plan/path", self._on_path, LATCHED)
        self.create_subscription(JointTrajectory, "auv/plan/fin_schedule", self._on_schedule, LATCHED)
        self.create_subscription(Odometry, "auv/odom", self._on_odom, 10)
        self.timer = None
        self._start_timer()
        self.create_timer(1.0, self._publish_diagnostics, clock=Clock(clock_type=ClockType.STEADY_TIME))
        p = self.params.values
        self.get_logger().info(f"mode {p['mode']}, gains kp {p['kp']:g} ki {p['ki']:g} kd {p['kd']:g}, "
                               f"{p['control_rate']:g} Hz")

    # ---- parameters -----------------------------------------------------------------------
    @staticmethod
    def _check(values):
        if abs(values["idle_fin_deg"]) > values["fin_limit_deg"]:
            raise ValueError("idle_fin_deg must be within the fin limit")

    @property
    def idle_fin(self) -> float:
        return math.radians(self.params["idle_fin_deg"])

    def _apply_gains(self):
        p = self.params.values
        self.pid.kp, self.pid.ki, self.pid.kd = p["kp"], p["ki"], p["kd"]
        self.pid.limit = math.radians(p["fin_limit_deg"])
        self.pid.derivative_tau = p["derivative_tau"]

    def _on_change(self, names):
        with self.lock:
            self._apply_gains()
        if "control_rate" in names:
            self._start_timer()
        self.get_logger().info(f"parameters changed: {sorted(names)}")

    def _start_timer(self):
        if self.timer is not None:
            self.destroy_timer(self.timer)
        self.timer = self.create_timer(1.0 / self.params["control_rate"], self._tick)

    # ---- inputs ---------------------------------------------------------------------------
    def _now(self) -> float:
        return self.get_clock().now().nanoseconds * 1e-9

    def _on_path(self, msg: Path):
        if len(msg.poses) < 2 or not all(pose_is_finite(p.pose) for p in msg.poses):
            self.get_logger().warn("ignoring a plan with fewer than two poses or non-finite poses")
            return
        times, pitch, _ = path_profile(msg)
        if not np.all(np.diff(times) > 0):
            self.get_logger().warn("ignoring a plan whose pose stamps do not increase")
            return
        with self.lock:
            replacing = self.plan is not None
            self.plan = (seconds(msg.header.stamp), times, pitch, np.gradient(pitch, times))
        self.get_logger().info(f"{'new' if replacing else 'plan'}: {len(times)} poses, t_f {times[-1]:.3f} s, "
                               f"starting at t = {self.plan[0]:.3f} s")

    def _on_schedule(self, msg: JointTrajectory):
        try:
            times, fins = schedule_of(msg)
        except (ValueError, IndexError) as exc:
            self.get_logger().warn(f"ignoring fin schedule: {exc}")
            return
        if times.size == 0 or not np.all(np.isfinite(fins)):
            self.get_logger().warn("ignoring an empty or non-finite fin schedule")
            return
        with self.lock:
            self.schedule = (seconds(msg.header.stamp), times, fins)

    def _on_odom(self, msg: Odometry):
        pose = msg.pose.pose
        if not pose_is_finite(pose):
            self.get_logger().warn("ignoring odometry with a non-finite pose", throttle_duration_sec=2.0)
            return
        stamp = seconds(msg.header.stamp)
        with self.lock:
            self.theta = pitch_of(pose.orientation)
            self.depth = pose.position.z
            # age from the message's own stamp (simulated time); unstamped: from its arrival
            self.odom_time = stamp if stamp > 0 else self._now()
        if self.params["control_on_odometry"] and (self.last_tick is None or self.odom_time > self.last_tick + 1e-9
                                                    or self.state != "tracking"):
            self._control(self.odom_time)  # at the odometry's own instant

    # ---- control --------------------------------------------------------------------------
    def _command(self, now: float):
        """(fin rad, state text) for this tick."""
        p = self.params.values
        if self.odom_time is None:
            return self.idle_fin, "waiting for odometry"
        if now - self.odom_time > p["odom_timeout"]:
            return self.idle_fin, f"failsafe: odometry {now - self.odom_time:.2f} s old"
        if self.plan is None:
            return self.idle_fin, "waiting for a plan"
        if self.depth <= p["surface_depth"]:
            return self.idle_fin, "surfaced"
        active = self._active_plan(p["mode"])
        if active is None:
            return self.idle_fin, "waiting for the plan's fin schedule"
        (stamp, times, pitch, rate), schedule = active
        tau = now - stamp
        if tau < 0:
            return self.idle_fin, "plan starts in the future"
        if tau > times[-1]:
            return self.idle_fin, "plan complete"
        reference = float(np.interp(tau, times, pitch))
        reference_rate = float(np.interp(tau, times, rate)) if p["reference_rate"] else 0.0
        self.error = reference - self.theta
        feedforward = 0.0
        if p["mode"] != "pid":
            _, starts, fins = schedule
            feedforward = float(fins[max(0, np.searchsorted(starts, tau, side="right") - 1)])
        if p["mode"] == "feedforward":
            limit = math.radians(p["fin_limit_deg"])
            return min(max(feedforward, -limit), limit), "tracking"
        dt = now - self.last_tick if self.last_tick is not None and now > self.last_tick else 1.0 / p["control_rate"]
        return self.pid.update(reference, self.theta, dt, feedforward, reference_rate), "tracking"

    def _active_plan(self, mode):
        """(path, schedule) to follow.  The feed-forward modes need both halves of one plan (same
        stamp): until a new path's schedule arrives, the previous complete plan stays active."""
        if mode == "pid":
            return self.plan, None
        if self.schedule is not None and abs(self.schedule[0] - self.plan[0]) < 1e-6:
            self.complete = (self.plan, self.schedule)
        return self.complete

    def _tick(self):
        now = self._now()
        if (self.params["control_on_odometry"] and self.odom_time is not None
                and now - self.odom_time <= self.params["odom_timeout"]):
            return  # the odometry drives the loop; the timer keeps only the failsafe
        self._control(now)

    def _control(self, now: float):
        with self.lock:
            fin, state = self._command(now)
            self.last_tick = now
            if state != "tracking":
                self.pid.reset()  # a later start of tracking begins without stale history
        self.fin = fin
        self.fin_pub.publish(Float64(data=float(fin)))
        if state != self.state:
            if state.startswith("failsafe"):  # rclpy wants one severity per call site
                self.get_logger().warn(f"{self.state} -> {state}")
            else:
                self.get_logger().info(f"{self.state} -> {state}")
            self.state = state
            self._publish_diagnostics()

    def _publish_diagnostics(self):
        p = self.params.values
        level = WARN if self.state.startswith("failsafe") else OK
        values = {"state": self.state, "mode": p["mode"], "kp": p["kp"], "ki": p["ki"], "kd": p["kd"],
                  "error_deg": math.degrees(self.error), "fin_deg": math.degrees(self.fin),
                  "integral": self.pid.integral}
        if self.plan is not None:
            values.update(plan_stamp=self.plan[0], plan_t_f=float(self.plan[1][-1]))
        self.diag_pub.publish(diagnostic_array(self.get_clock().now().to_msg(), "auv_bangbang: pid_node",
                                               level, self.state, values))


def main(args=None) -> int:
    return run_node(PidNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
