"""``sim_node``: integrates an AUV depth-plane model and publishes its state and the sim clock.

Topics (relative names, so ``-r __ns:=/vehicle1`` moves them; ``/clock`` and ``/diagnostics``
are global):

* publishes ``auv/odom`` (``nav_msgs/Odometry``) at ``odom_rate`` Hz of simulated time.
  Frames follow the maritime convention of REP-156 drafts and MAVROS/PX4: the world frame
  ``odom_ned`` (x north = the vehicle's forward track, y east, z down = depth) and the body
  frame ``base_link_frd`` (forward, right, down).  ``pose.position`` = (x, 0, z),
  ``pose.orientation`` = the pitch quaternion (w, x, y, z) = (cos theta/2, 0, sin theta/2, 0)
  (positive theta nose-up), ``twist.linear`` = (u, 0, w), ``twist.angular`` = (0, q, 0).
* publishes ``auv/state`` (``std_msgs/Float64MultiArray``): [t, u, w, q, theta, x, z, fin],
  the model state as the planner uses it, with simulated time t (s) and the applied fin (rad).
* publishes ``/clock`` (``rosgraph_msgs/Clock``) every step; it runs ``real_time_factor``
  times faster than the wall clock (other nodes use ``use_sim_time:=true``).
* publishes ``/diagnostics``: running / surfaced / diverged, once a second and on each event.
* subscribes ``auv/fin_cmd`` (``std_msgs/Float64``, rad): saturated at the fin limit; a
  non-finite command is ignored (throttled warning) and the last valid command is held.
* service ``auv/sim/reset`` (``std_srvs/Trigger``): back to the initial state, fin neutral.
* service ``auv/sim/pause`` (``std_srvs/SetBool``): data true freezes simulated time (the clock
  and state are still republished), false resumes; ``start_paused`` starts frozen.

On surfacing (depth reaches 0) the state is held at the surfacing point (``stop_at_surface``);
on divergence (non-finite state, |u| or |w| > 50 m/s, |q| > 10 rad/s) integration stops at the
last valid state.  Both are reported; the node keeps serving, and ``reset`` starts again.
"""

from __future__ import annotations

import math
import time

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import SetBool, Trigger

from auv_bangbang.auv_models import ABSURD_RATE, ABSURD_SPEED
from auv_bangbang.integrate import rk4_steps
from auv_bangbang.ros_convert import pose_of, time_msg
from auv_bangbang.ros_common import ERROR, MODEL_PARAMS, OK, Param, ParameterSet, diagnostic_array, \
    model_from_parameters, run_node
from diagnostic_msgs.msg import DiagnosticArray

STATE_LAYOUT = "t,u,w,q,theta,x,z,fin"

SIM_PARAMS = MODEL_PARAMS + (
    Param("integration_step", 0.005, "RK4 step (s of simulated time); each odometry period is split "
          "into a whole number of steps no longer than this.", 1e-4, 0.1, read_only=True),
    Param("odom_rate", 20.0, "Odometry, state and clock publication rate (Hz of simulated time).", 1.0, 200.0),
    Param("real_time_factor", 1.0, "Simulated seconds per wall-clock second.", 0.1, 100.0),
    Param("start_paused", False, "Start with simulated time frozen until auv/sim/pause is called "
          "with data: false (lets a client plan before the vehicle moves).", read_only=True),
    Param("lockstep", False, "Advance a step only once a fin command arrived after the previous one "
          "(or lockstep_timeout passed): a controller at the odometry rate then closes the loop "
          "without transport jitter, whatever the real-time factor."),
    Param("lockstep_timeout", 0.5, "Longest wait for a fin command in lockstep (s of wall time).", 0.001, 10.0),
    Param("stop_at_surface", True, "Hold the state when the depth reaches 0 (the model is not valid above)."),
    Param("world_frame", "odom_ned", "Odometry header frame (world, NED)."),
    Param("body_frame", "base_link_frd", "Odometry child frame (body, forward-right-down)."),
)


def state_is_valid(x) -> bool:
    return bool(np.all(np.isfinite(x)) and abs(x[0]) <= ABSURD_SPEED and abs(x[1]) <= ABSURD_SPEED
                and abs(x[2]) <= ABSURD_RATE)


class SimNode(Node):
    """The simulator: one model, a fixed-step RK4, a simulated clock."""

    def __init__(self):
        super().__init__("sim_node")
        self.params = ParameterSet(self, SIM_PARAMS, check=model_from_parameters, on_change=self._on_change)
        self.model = model_from_parameters(self.params.values)
        self.odom_pub = self.create_publisher(Odometry, "auv/odom", 10)
        self.state_pub = self.create_publisher(Float64MultiArray, "auv/state", 10)
        self.clock_pub = self.create_publisher(Clock, "/clock", 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_subscription(Float64, "auv/fin_cmd", self._on_fin, 10)
        self.create_service(Trigger, "auv/sim/reset", self._on_reset)
        self.create_service(SetBool, "auv/sim/pause", self._on_pause)
        self.paused = self.params["start_paused"]
        self.commanded = False
        self.last_step_wall = time.monotonic()
        self.last_paused_publish = 0.0
        self.ticks = 0          # simulated time = ticks * period
        self.time_offset = 0.0  # simulated time at the last period change
        self.event_time = None
        self._reset_state()
        # compile the integrator before the clock starts
        rk4_steps(self.model.dynamics, self.state, 0.0, 1e-3, 1)
        self.timer = None
        self._start_timer()
        self.diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        self.wall_start, self.sim_start = time.monotonic(), 0.0
        self.get_logger().info(
            f"model {self.model.name} ({self.model.description}), fin limit "
            f"{math.degrees(self.model.fin_limit):g} deg, start {np.round(self.state, 4).tolist()}, "
            f"{self.params['odom_rate']:g} Hz, real-time factor {self.params['real_time_factor']:g}")

    # ---- time -----------------------------------------------------------------------------
    @property
    def period(self) -> float:
        return 1.0 / self.params["odom_rate"]

    @property
    def sim_time(self) -> float:
        return self.time_offset + self.ticks * self.period

    def _start_timer(self):
        if self.timer is not None:
            self.destroy_timer(self.timer)
        self.timer = self.create_timer(self.period / self.params["real_time_factor"], self._tick)

    def _on_change(self, names):
        if "odom_rate" in names:
            self.time_offset, self.ticks = self.sim_time, 0
        if names & {"odom_rate", "real_time_factor"}:
            self._start_timer()
            self.wall_start, self.sim_start = time.monotonic(), self.sim_time

    # ---- state ----------------------------------------------------------------------------
    def _reset_state(self):
        self.state = self.model.start.copy()
        self.fin = 0.0
        self.status = "running"
        self.reason = ""
        self.event_time = None

    def _on_reset(self, _request, response):
        self._reset_state()
        response.success = True
        response.message = f"reset to {np.round(self.state, 6).tolist()} at t = {self.sim_time:.3f} s"
        self.get_logger().info(response.message)
        self._publish_diagnostics()
        return response

    def _on_pause(self, request, response):
        self.paused = bool(request.data)
        response.success = True
        response.message = f"{'paused' if self.paused else 'running'} at t = {self.sim_time:.3f} s"
        self.get_logger().info(response.message)
        return response

    def _on_fin(self, msg: Float64):
        value = msg.data
        if not math.isfinite(value):
            self.get_logger().warn(f"ignoring non-finite fin command {value}; holding "
                                   f"{math.degrees(self.fin):.3f} deg", throttle_duration_sec=2.0)
            return
        limit = self.model.fin_limit
        self.fin = min(max(value, -limit), limit)
        self.commanded = True

    def _tick(self):
        if self.paused:  # simulated time stands still; state and clock are republished at 10 Hz
            if time.monotonic() - self.last_paused_publish >= 0.1:
                self.last_paused_publish = time.monotonic()
                self._publish_state()
            return
        if self.params["lockstep"] and not self.commanded:
            if time.monotonic() - self.last_step_wall < self.params["lockstep_timeout"]:
                return  # wait for the controller's answer to the last step
        self.commanded = False
        self.last_step_wall = time.monotonic()
        t0 = self.sim_time
        if self.status == "running":
            n = max(1, math.ceil(self.period / self.params["integration_step"] - 1e-9))
            step = self.period / n
            path = rk4_steps(self.model.dynamics, self.state, self.fin, step, n)
            self._advance(path, t0, step)
        self.ticks += 1
        self._publish_state()

    def _advance(self, path, t0, step):
        for i in range(1, path.shape[0]):
            x = path[i]
            if not state_is_valid(x):
                self.state = path[i - 1].copy()
                self.status, self.event_time = "diverged", t0 + (i - 1) * step
                self.reason = (f"state left the validity box at t = {t0 + i * step:.3f} s "
                               f"(|u|,|w| <= {ABSURD_SPEED} m/s, |q| <= {ABSURD_RATE} rad/s, finite)")
                self.get_logger().error(f"{self.model.name} diverged: {self.reason}; integration stopped")
                self._publish_diagnostics()
                return
            if x[5] <= 0.0 and self.params["stop_at_surface"]:
                prev = path[i - 1]
                a = prev[5] / (prev[5] - x[5]) if prev[5] > x[5] else 1.0
                self.state = prev + a * (x - prev)
                self.state[5] = 0.0
                self.status, self.event_time = "surfaced", t0 + (i - 1 + a) * step
                self.reason = (f"surfaced at t = {self.event_time:.3f} s, pitch "
                               f"{math.degrees(self.state[3]):.3f} deg")
                self.get_logger().info(self.reason)
                self._publish_diagnostics()
                return
        self.state = path[-1].copy()

    # ---- output ---------------------------------------------------------------------------
    def _publish_state(self):
        t = self.sim_time
        stamp = time_msg(t)
        u, w, q, theta, x, z = (float(v) for v in self.state)
        odom = Odometry()
        odom.header.stamp = stamp
        odom.header.frame_id = self.params["world_frame"]
        odom.child_frame_id = self.params["body_frame"]
        odom.pose.pose = pose_of(x, z, theta)
        odom.twist.twist.linear.x, odom.twist.twist.linear.z = u, w
        odom.twist.twist.angular.y = q
        self.odom_pub.publish(odom)
        msg = Float64MultiArray(data=[t, u, w, q, theta, x, z, float(self.fin)])
        msg.layout.dim = [MultiArrayDimension(label=STATE_LAYOUT, size=8, stride=8)]
        self.state_pub.publish(msg)
        # the clock last: a controller woken by it finds this step's odometry already sent
        self.clock_pub.publish(Clock(clock=stamp))

    def _publish_diagnostics(self):
        level = {"running": OK, "surfaced": OK, "diverged": ERROR}[self.status]
        message = self.status if not self.reason else f"{self.status}: {self.reason}"
        wall = time.monotonic() - self.wall_start
        values = {"status": self.status, "paused": self.paused, "sim_time": self.sim_time, "depth": float(self.state[5]),
                  "pitch_deg": math.degrees(self.state[3]), "surge": float(self.state[0]),
                  "fin_deg": math.degrees(self.fin), "model": self.model.name,
                  "real_time_factor_achieved": (self.sim_time - self.sim_start) / wall if wall > 0 else 0.0}
        if self.event_time is not None:
            values["event_time"] = self.event_time
        self.diag_pub.publish(diagnostic_array(time_msg(self.sim_time), "auv_bangbang: sim_node", level,
                                               message, values, hardware_id=self.model.name))


def main(args=None) -> int:
    return run_node(SimNode, args)


if __name__ == "__main__":
    raise SystemExit(main())
