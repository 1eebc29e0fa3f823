"""
Shared rclpy helpers for the package's nodes: validated parameters, diagnostics, main().

Parameters are declared with descriptors (description with unit, range, read-only) and
validated here rather than by rclpy's type check, so a YAML ``50`` for a double is accepted as
``50.0`` and every rejection carries a reason, at start-up (the node exits with it) and at run
time (``set_parameters`` returns it).
"""

from __future__ import annotations

from dataclasses import dataclass
import functools
import math
from typing import Any, Callable, Optional, Sequence

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    SetParametersResult,
)
import rclpy
from rclpy.exceptions import ParameterException
import rclpy.executors
from rclpy.executors import ExternalShutdownException

from .node_main import stop_requested


__all__ = [
    'Param',
    'ParameterSet',
    'diagnostic_array',
    'run_node',
    'OK',
    'WARN',
    'ERROR',
]

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


@dataclass(frozen=True)
class Param:
    """
    One node parameter: default (its type is the parameter's type), description, limits.

    ``default_from(values)``, if given, is the default instead, from the values of the
    parameters declared before it (a preset's value, say).
    """

    name: str
    default: Any
    description: str
    low: Optional[float] = None
    high: Optional[float] = None
    choices: Optional[Sequence[str]] = None
    read_only: bool = False
    default_from: Optional[Callable[[dict], Any]] = None

    def descriptor(self) -> ParameterDescriptor:
        text = self.description
        if self.choices:
            text += f' One of: {", ".join(self.choices)}.'
        desc = ParameterDescriptor(
            name=self.name, description=text, read_only=self.read_only, dynamic_typing=True
        )
        if (
            self.low is not None
            and self.high is not None
            and not isinstance(self.default, (list, str))
        ):
            if isinstance(self.default, int) and not isinstance(self.default, bool):
                desc.integer_range = [
                    IntegerRange(from_value=int(self.low), to_value=int(self.high), step=0)
                ]
            else:
                desc.floating_point_range = [
                    FloatingPointRange(
                        from_value=float(self.low), to_value=float(self.high), step=0.0
                    )
                ]
        return desc

    def coerce(self, value):
        """Return the validated value; raises ValueError with a reason."""
        kind = type(self.default)
        if isinstance(self.default, bool):
            if not isinstance(value, bool):
                raise ValueError(f'{self.name} must be true or false, got {value!r}')
            return value
        if isinstance(self.default, (int, float)):
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f'{self.name} must be a number, got {value!r}')
            if kind is int:
                if float(value) != int(value):
                    raise ValueError(f'{self.name} must be an integer, got {value!r}')
                value = int(value)
            else:
                value = float(value)
            if not math.isfinite(value):
                raise ValueError(f'{self.name} must be finite, got {value!r}')
            self._check_range(value)
            return value
        if isinstance(self.default, str):
            if not isinstance(value, str):
                raise ValueError(f'{self.name} must be a string, got {value!r}')
            if self.choices and value not in self.choices:
                raise ValueError(f'{self.name} must be one of {list(self.choices)}, got {value!r}')
            return value
        if isinstance(self.default, list):
            values = (
                list(value)
                if isinstance(value, (list, tuple)) or hasattr(value, 'tolist')
                else None
            )
            if values is None:
                raise ValueError(f'{self.name} must be a list, got {value!r}')
            if all(isinstance(v, str) for v in values) and (
                not self.default or isinstance(self.default[0], str)
            ):
                return [str(v) for v in values]
            try:
                numbers = [float(v) for v in values]
            except (TypeError, ValueError):
                raise ValueError(f'{self.name} must be a list of numbers, got {value!r}') from None
            if not all(math.isfinite(v) for v in numbers):
                raise ValueError(f'{self.name} must hold finite numbers, got {value!r}')
            for v in numbers:
                self._check_range(v)
            return numbers
        raise TypeError(f'unsupported parameter type for {self.name}')  # pragma: no cover

    def _check_range(self, value):
        if self.low is not None and value < self.low:
            raise ValueError(f'{self.name} = {value} is below its minimum {self.low}')
        if self.high is not None and value > self.high:
            raise ValueError(f'{self.name} = {value} is above its maximum {self.high}')


class ParameterSet:
    """
    Declares ``specs`` on ``node``, validates them now and on every later change.

    ``check(values)`` (optional) validates the combination and raises ValueError;
    ``on_change(names)`` is called after an accepted run-time change.  ``values`` holds the
    current validated values by name.
    """

    def __init__(
        self,
        node,
        specs: Sequence[Param],
        check: Optional[Callable[[dict], None]] = None,
        on_change: Optional[Callable[[set], None]] = None,
    ):
        self.specs = {spec.name: spec for spec in specs}
        self.check = check
        self.on_change = on_change
        self.values = {}
        for spec in specs:
            default = spec.default if spec.default_from is None else spec.default_from(self.values)
            try:
                raw = node.declare_parameter(spec.name, default, spec.descriptor()).value
            except ParameterException as exc:
                raise ValueError(f'parameter {spec.name}: {exc}') from None
            self.values[spec.name] = spec.coerce([] if raw is None else raw)
        if check is not None:
            check(dict(self.values))
        node.add_on_set_parameters_callback(self._on_set)

    def __getitem__(self, name):
        return self.values[name]

    def _on_set(self, parameters) -> SetParametersResult:
        updated = dict(self.values)
        try:
            for param in parameters:
                spec = self.specs.get(param.name)
                if spec is None:
                    continue  # another owner's parameter (e.g. use_sim_time)
                if spec.read_only:
                    raise ValueError(f'{param.name} is read-only (set it at start-up)')
                updated[param.name] = spec.coerce(param.value)
            if self.check is not None:
                self.check(dict(updated))
        except ValueError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        changed = {name for name in updated if updated[name] != self.values[name]}
        self.values = updated
        if changed and self.on_change is not None:
            self.on_change(changed)
        return SetParametersResult(successful=True)


#: the managed nodes' start-up: configure and activate without a lifecycle manager
AUTOSTART = Param(
    'autostart',
    True,
    'Configure and activate at start-up (ros2 run, the launch file); false: start unconfigured '
    'and wait for the lifecycle_msgs transitions of a lifecycle manager.',
    read_only=True,
)


def transition(method):
    """
    Wrap a lifecycle transition callback: an exception is logged and fails the transition.

    (rclpy turns an exception in a transition into an error without a word.)
    """
    from rclpy.lifecycle import TransitionCallbackReturn

    @functools.wraps(method)
    def logged(node, state):
        try:
            return method(node, state)
        except Exception as exc:  # noqa: BLE001 - reported, the node stays where it was
            node.get_logger().error(f'{method.__name__} failed: {exc}')
            return TransitionCallbackReturn.FAILURE

    return logged


def autostart(node) -> None:
    """
    Configure and activate the lifecycle ``node`` if its ``autostart`` parameter says so.

    A transition that fails raises ValueError with the node's name: started by hand, a node
    that cannot configure itself exits with the reason (its log has the details).
    """
    from rclpy.lifecycle import TransitionCallbackReturn

    if not node.params['autostart']:
        node.get_logger().info('unconfigured: waiting for a lifecycle manager (autostart false)')
        return
    for name, trigger in (
        ('configure', node.trigger_configure),
        ('activate', node.trigger_activate),
    ):
        if trigger() != TransitionCallbackReturn.SUCCESS:
            raise ValueError(f'{node.get_name()}: the {name} transition failed at start-up')


def diagnostic_array(
    stamp, name: str, level, message: str, values: dict, hardware_id: str = ''
) -> DiagnosticArray:
    """Return a one-status DiagnosticArray; values as strings (floats to 6 significant digits)."""

    def text(v):
        if isinstance(v, float):
            return f'{v:.6g}'
        if isinstance(v, (list, tuple, np.ndarray)):
            return '[' + ', '.join(x if isinstance(x, str) else text(float(x)) for x in v) + ']'
        return str(v)

    status = DiagnosticStatus(
        level=level,
        name=name,
        message=message,
        hardware_id=hardware_id,
        values=[KeyValue(key=k, value=text(v)) for k, v in values.items()],
    )
    array = DiagnosticArray(status=[status])
    array.header.stamp = stamp
    return array


def run_node(factory: Callable, args=None, executor_factory: Optional[Callable] = None) -> int:
    """
    Init rclpy, build the node, spin, shut down; the exit status.

    An invalid configuration exits 1 with its reason.  Ctrl-C or SIGTERM at any moment (while
    the node is built, while it spins) exits 0 without a traceback: rclpy's signal handler shuts
    the context down, and whatever that interrupts (creating a timer, waiting) is the stop.
    """
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        if stop_requested():  # a stop that came just before rclpy's handlers were in place
            return 0
        # the executor first: built in microseconds, where a node can take seconds (compiling):
        # a stop that shuts the context down in the middle of an executor's constructor leaves a
        # half-built object whose destructor prints a traceback
        executor = (
            executor_factory() if executor_factory else rclpy.executors.SingleThreadedExecutor()
        )
        node = factory()
        executor.add_node(node)
        executor.spin()
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ValueError as exc:
        if rclpy.ok():
            rclpy.logging.get_logger('auv_bangbang').fatal(f'invalid configuration: {exc}')
            code = 1
    except Exception:  # noqa: BLE001 - an error is a bug unless the context was shut down under it
        if rclpy.ok():
            raise
    finally:
        try:
            if node is not None:
                node.destroy_node()
        except Exception:  # noqa: BLE001 - destroying after a shutdown may fail: nothing left
            pass
        rclpy.try_shutdown()
    return code
