"""
``sim_node``: integrates an AUV depth-plane model and publishes its state and the sim clock.

Topics (relative names, so ``-r __ns:=/vehicle1`` moves them; ``/clock`` and ``/diagnostics``
are global):

* publishes ``auv/odom`` (``nav_msgs/Odometry``) at ``odom_rate`` Hz of simulated time.
  Frames follow the maritime convention of REP-156 drafts and MAVROS/PX4: the world frame
  ``odom_ned`` (x north = the vehicle's forward track, y east, z down = depth) and the body
  frame ``base_link_frd`` (forward, right, down).  ``pose.position`` = (x, 0, z),
  ``pose.orientation`` = the pitch quaternion (w, x, y, z) = (cos theta/2, 0, sin theta/2, 0)
  (positive theta nose-up), ``twist.linear`` = (u, 0, w), ``twist.angular`` = (0, q, 0).
* publishes ``auv/state`` (``std_msgs/Float64MultiArray``): [t, u, w, q, theta, x, z, fin,
  fin_cmd], the model state as the planner uses it, with simulated time t (s), the actual fin
  and the fin commanded (rad).
* publishes ``auv/joint_states`` (``sensor_msgs/JointState``, joint ``fin_joint``): the actual
  fin (rad, after saturation and the servo ``fin_time_constant``, ``fin_rate_limit_deg_s``) at
  the end of the step that ends at the stamp, and its rate (rad/s), with every odometry step;
  the actuator feedback the planner's estimator pairs with the odometry by stamp.
* publishes ``/clock`` (``rosgraph_msgs/Clock``) every step; it runs ``real_time_factor``
  times faster than the wall clock (other nodes use ``use_sim_time:=true``).
* publishes ``/diagnostics``: running / surfaced / diverged, once a second and on each event.
* subscribes ``auv/fin_cmd`` (``std_msgs/Float64``, rad): saturated at the fin limit; a
  non-finite command is ignored (throttled warning) and the last valid command is held.
* service ``auv/sim/reset`` (``std_srvs/Trigger``): back to the initial state, fin neutral.
* service ``auv/sim/pause`` (``std_srvs/SetBool``): data true freezes simulated time (the clock
  and state are still republished), false resumes; ``start_paused`` starts frozen.

The simulated vehicle need not be the planner's model: ``truth_model`` makes it another model
family (Fossen's REMUS 100 under a planner on Prestero's), ``truth_constants`` changes constants of
the simulated vehicle only (on top of the shared ``model_constants`` when the family is the
same), ``current`` adds a water
current, ``odom_noise`` (seeded by ``noise_seed``) and ``odom_latency`` make the odometry a
measurement (see :mod:`auv_bangbang.vehicle.truth`); ``auv/state`` stays the true state.

On surfacing (depth reaches 0) the state is held at the surfacing point (``stop_at_surface``);
on divergence (non-finite state, |u| or |w| > 50 m/s, |q| > 10 rad/s) integration stops at the
last valid state.  Both are reported; the node keeps serving, and ``reset`` starts again.
"""

from __future__ import annotations

import math
import time

from auv_bangbang.ros.common import (
    diagnostic_array,
    ERROR,
    OK,
    Param,
    ParameterSet,
    run_node,
)
from auv_bangbang.ros.convert import pose_of, time_msg
from auv_bangbang.ros.model_params import model_from_parameters, MODEL_PARAMS
from auv_bangbang.solver.integrate import rk4_steps
from auv_bangbang.vehicle.actuator import fin_actuator
from auv_bangbang.vehicle.models import TRUTH_MODELS
from auv_bangbang.vehicle.truth import NOISE_ORDER, SensorModel, TruthSimulator
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64, Float64MultiArray, MultiArrayDimension
from std_srvs.srv import SetBool, Trigger


STATE_LAYOUT = 't,u,w,q,theta,x,z,fin,fin_cmd'
#: Wall time (s) between republished states while the simulation is paused.
PAUSED_PUBLISH_PERIOD = 0.1

SIM_PARAMS = MODEL_PARAMS + (
    Param(
        'integration_step',
        0.005,
        'RK4 step (s of simulated time); each odometry period is split '
        'into a whole number of steps no longer than this.',
        1e-4,
        0.1,
        read_only=True,
    ),
    Param(
        'odom_rate',
        20.0,
        'Odometry, state and clock publication rate (Hz of simulated time).',
        1.0,
        200.0,
    ),
    Param('real_time_factor', 1.0, 'Simulated seconds per wall-clock second.', 0.1, 100.0),
    Param(
        'start_paused',
        False,
        'Start with simulated time frozen until auv/sim/pause is called '
        'with data: false (lets a client plan before the vehicle moves).',
        read_only=True,
    ),
    Param(
        'lockstep',
        False,
        'Advance a step only once a fin command arrived after the previous one '
        '(or lockstep_timeout passed): a controller at the odometry rate then closes the loop '
        'without transport jitter, whatever the real-time factor.',
    ),
    Param(
        'lockstep_timeout',
        0.5,
        'Longest wait for a fin command in lockstep (s of wall time).',
        0.001,
        10.0,
    ),
    Param(
        'stop_at_surface',
        True,
        'Hold the state when the depth reaches 0 (the model is not valid above).',
    ),
    Param('world_frame', 'odom_ned', 'Odometry header frame (world, NED).'),
    Param('body_frame', 'base_link_frd', 'Odometry child frame (body, forward-right-down).'),
    Param('fin_joint', 'stern_plane', 'Joint name of the fin on auv/joint_states.'),
    Param(
        'truth_model',
        '',
        "The simulated vehicle's model family, if not the shared model's ('' = the same): e.g. "
        "'fossen_remus100' flies Fossen's REMUS 100 under a planner on Prestero's "
        '(model_constants then apply to the planner only).',
        choices=('',) + TRUTH_MODELS,
        read_only=True,
    ),
    Param(
        'truth_constants',
        [''],
        'Constants of the simulated vehicle only, applied after model_constants '
        "(the planner does not see them): 'name=value', 'name*factor', '*=factor' (every "
        'hydrodynamic '
        "coefficient and the thrust), e.g. ['M_uud*0.9', 'Z_ww=-144'].",
        read_only=True,
    ),
    Param(
        'current',
        [0.0, 0.0],
        'Constant water current [north, down] (m/s) added to the kinematics '
        "(the model's velocities are relative to the water).",
        -5.0,
        5.0,
        read_only=True,
    ),
    Param(
        'odom_noise',
        [0.0] * 6,
        'Odometry noise standard deviations [depth m, pitch rad, u m/s, w m/s, '
        'q rad/s, x m], white Gaussian; all 0 = exact odometry.',
        0.0,
        100.0,
        read_only=True,
    ),
    Param(
        'noise_seed',
        0,
        'Seed of the odometry noise (same seed: same noise at the same instants).',
        0,
        2**31 - 1,
        read_only=True,
    ),
    Param(
        'fin_time_constant',
        -1.0,
        "The fin servo's first-order lag (s); 0 = an ideal fin; -1 = the model's (remus100 "
        '0.1 s, paper ideal).',
        -1.0,
        10.0,
        read_only=True,
    ),
    Param(
        'fin_rate_limit_deg_s',
        -1.0,
        "The fin servo's rate limit (deg/s); 0 = none; -1 = the model's (none).",
        -1.0,
        10000.0,
        read_only=True,
    ),
    Param(
        'odom_latency',
        0.0,
        'Odometry carries the state this many seconds (simulated) earlier, '
        'stamped at that instant.',
        0.0,
        10.0,
        read_only=True,
    ),
)


def truth_from_parameters(values: dict):
    """Return (vehicle model, sensor model, fin actuator) of sim_node parameters; ValueError."""
    model = model_from_parameters(values, family=values['truth_model'])
    model = model.with_constants(values['truth_constants'])
    current = values['current']
    if len(current) != 2:
        raise ValueError(f'current must be [north, down] (2 numbers), got {current}')
    if any(current):
        model = model.with_current(*current)
    noise = values['odom_noise']
    if len(noise) != 6:
        raise ValueError(
            f'odom_noise must hold 6 standard deviations [{", ".join(NOISE_ORDER)}], got {noise}'
        )
    sensor = SensorModel(
        noise=tuple(noise), latency=values['odom_latency'], seed=values['noise_seed']
    )
    rate = values['fin_rate_limit_deg_s']
    actuator = fin_actuator(
        model.name, values['fin_time_constant'], math.radians(rate) if rate >= 0 else None
    )
    return model, sensor, actuator


class SimNode(Node):
    """The simulator: one model, a fixed-step RK4, a simulated clock."""

    def __init__(self):
        super().__init__('sim_node')
        self.params = ParameterSet(
            self, SIM_PARAMS, check=truth_from_parameters, on_change=self._on_change
        )
        self.model, sensor, actuator = truth_from_parameters(self.params.values)
        self.sim = TruthSimulator(
            self.model,
            self.params['integration_step'],
            sensor,
            stop_at_surface=self.params['stop_at_surface'],
            actuator=actuator,
        )
        self.odom_pub = self.create_publisher(Odometry, 'auv/odom', 10)
        self.state_pub = self.create_publisher(Float64MultiArray, 'auv/state', 10)
        self.joint_pub = self.create_publisher(JointState, 'auv/joint_states', 10)
        self.clock_pub = self.create_publisher(Clock, '/clock', 10)
        self.diag_pub = self.create_publisher(DiagnosticArray, '/diagnostics', 10)
        self.create_subscription(Float64, 'auv/fin_cmd', self._on_fin, 10)
        self.create_service(Trigger, 'auv/sim/reset', self._on_reset)
        self.create_service(SetBool, 'auv/sim/pause', self._on_pause)
        self.paused = self.params['start_paused']
        self.commanded = False
        self.last_step_wall = time.monotonic()
        self.ticks = 0  # simulated time = ticks * period
        self.time_offset = 0.0  # simulated time at the last period change
        # compile the integrator before the clock starts
        rk4_steps(self.model.dynamics, self.sim.state, 0.0, 1e-3, 1)
        self.timer = None
        self._start_timer()
        self.diag_timer = self.create_timer(1.0, self._publish_diagnostics)
        self.wall_start, self.sim_start = time.monotonic(), 0.0
        self.get_logger().info(
            f'model {self.model.name} ({self.model.description}), fin limit '
            f'{math.degrees(self.model.fin_limit):g} deg, start '
            f'{np.round(self.sim.state, 4).tolist()}, '
            f'truth model {self.params["truth_model"] or "(the shared model)"}, '
            f'truth constants {[e for e in self.params["truth_constants"] if e.strip()]}, '
            f'current {self.model.current} m/s, odometry noise {list(sensor.noise)}, '
            f'latency {sensor.latency:g} s, '
            f'{self.params["odom_rate"]:g} Hz, real-time factor '
            f'{self.params["real_time_factor"]:g}'
        )

    # ---- time -----------------------------------------------------------------------------
    @property
    def period(self) -> float:
        return 1.0 / self.params['odom_rate']

    @property
    def sim_time(self) -> float:
        return self.time_offset + self.ticks * self.period

    def _start_timer(self):
        if self.timer is not None:
            self.destroy_timer(self.timer)
        # paused, nothing is integrated: the timer only republishes the state and the clock, at
        # 10 Hz, instead of waking the node every step (0.005 s at 20 Hz and 10x)
        if self.paused:
            period = PAUSED_PUBLISH_PERIOD
        else:
            period = self.period / self.params['real_time_factor']
        self.timer = self.create_timer(period, self._tick)

    def _on_change(self, names):
        self.sim.stop_at_surface = self.params['stop_at_surface']
        if 'odom_rate' in names:
            self.time_offset, self.ticks = self.sim_time, 0
        if names & {'odom_rate', 'real_time_factor'}:
            self._start_timer()
            self.wall_start, self.sim_start = time.monotonic(), self.sim_time

    # ---- state ----------------------------------------------------------------------------
    def _on_reset(self, _request, response):
        self.sim.reset(self.sim_time)
        response.success = True
        response.message = (
            f'reset to {np.round(self.sim.state, 6).tolist()} at t = {self.sim_time:.3f} s'
        )
        self.get_logger().info(response.message)
        self._publish_diagnostics()
        return response

    def _on_pause(self, request, response):
        if self.paused != bool(request.data):
            self.paused = bool(request.data)
            self._start_timer()
        response.success = True
        response.message = f'{"paused" if self.paused else "running"} at t = {self.sim_time:.3f} s'
        self.get_logger().info(response.message)
        return response

    def _on_fin(self, msg: Float64):
        value = msg.data
        if not math.isfinite(value):
            self.get_logger().warn(
                f'ignoring non-finite fin command {value}; holding '
                f'{math.degrees(self.sim.fin):.3f} deg',
                throttle_duration_sec=2.0,
            )
            return
        self.sim.set_fin(value)
        self.commanded = True

    def _tick(self):
        if self.paused:  # simulated time stands still; state and clock are republished
            self._publish_state()
            return
        if self.params['lockstep'] and not self.commanded:
            if time.monotonic() - self.last_step_wall < self.params['lockstep_timeout']:
                return  # wait for the controller's answer to the last step
        self.commanded = False
        self.last_step_wall = time.monotonic()
        status = self.sim.status
        self.sim.advance(self.time_offset + (self.ticks + 1) * self.period)
        self.ticks += 1
        if self.sim.status != status:
            if self.sim.status == 'diverged':
                self.get_logger().error(
                    f'{self.model.name} diverged: {self.sim.reason}; integration stopped'
                )
            else:
                self.get_logger().info(self.sim.reason)
            self._publish_diagnostics()
        self._publish_state()

    # ---- output ---------------------------------------------------------------------------
    def _publish_state(self):
        t = self.sim_time
        stamp = time_msg(t)
        measured = self.sim.measure()
        u, w, q, theta, x, z = (float(v) for v in measured.state)
        odom = Odometry()
        odom.header.stamp = time_msg(measured.stamp)
        odom.header.frame_id = self.params['world_frame']
        odom.child_frame_id = self.params['body_frame']
        odom.pose.pose = pose_of(x, z, theta)
        odom.twist.twist.linear.x, odom.twist.twist.linear.z = u, w
        odom.twist.twist.angular.y = q
        self.odom_pub.publish(odom)
        sim = self.sim
        msg = Float64MultiArray(
            data=[t, *(float(v) for v in sim.state), float(sim.fin), float(sim.fin_command)]
        )
        msg.layout.dim = [MultiArrayDimension(label=STATE_LAYOUT, size=9, stride=9)]
        self.state_pub.publish(msg)
        # the actual fin at the end of the step just integrated and its rate (an ideal fin: the
        # command held over the step; set_fin between steps applies to the next)
        joint = JointState(
            name=[self.params['fin_joint']],
            position=[float(sim.fin)],
            velocity=[float(sim.fin_rate)],
        )
        joint.header.stamp = stamp
        self.joint_pub.publish(joint)
        # the clock last: a controller woken by it finds this step's odometry already sent
        self.clock_pub.publish(Clock(clock=stamp))

    def _publish_diagnostics(self):
        sim = self.sim
        level = {'running': OK, 'surfaced': OK, 'diverged': ERROR}[sim.status]
        message = sim.status if not sim.reason else f'{sim.status}: {sim.reason}'
        wall = time.monotonic() - self.wall_start
        values = {
            'status': sim.status,
            'paused': self.paused,
            'sim_time': self.sim_time,
            'depth': float(sim.state[5]),
            'pitch_deg': math.degrees(sim.state[3]),
            'surge': float(sim.state[0]),
            'fin_deg': math.degrees(sim.fin),
            'model': self.model.name,
            'real_time_factor_achieved': (self.sim_time - self.sim_start) / wall
            if wall > 0
            else 0.0,
        }
        if sim.event_time is not None:
            values['event_time'] = sim.event_time
        self.diag_pub.publish(
            diagnostic_array(
                time_msg(self.sim_time),
                'auv_bangbang: sim_node',
                level,
                message,
                values,
                hardware_id=self.model.name,
            )
        )


def main(args=None) -> int:
    return run_node(SimNode, args)


if __name__ == '__main__':
    raise SystemExit(main())
