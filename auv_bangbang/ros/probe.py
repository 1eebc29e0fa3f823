"""
A client-side rclpy helper: its own context and domain, topic recorders, service calls.

Used by the demo and the tests to talk to the nodes over real topics without touching the
global rclpy context (several probes can live in one process, one per domain).
"""

from __future__ import annotations

import time
from typing import Callable, Optional

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from .convert import LATCHED  # re-exported for clients


__all__ = ['RosProbe', 'LATCHED']


#: Depth of the probe's queue of action feedback (a goal's feedback outlives its result here).
FEEDBACK_DEPTH = 100


class _GoalFeedback:
    """
    Collect the feedback of the goal last sent, from the action's feedback topic.

    rclpy's client forgets a goal's feedback callback once its result arrives, so feedback
    still queued then (a client a few messages behind) is lost; this subscription keeps it.
    """

    def __init__(self):
        self.target: Optional[list] = None
        self.uuid: Optional[bytes] = None
        self.early: list = []  # feedback that came before the goal's acceptance was seen

    def expect(self, target: Optional[list]) -> None:
        self.target, self.uuid, self.early = target, None, []

    def accepted(self, uuid: bytes) -> None:
        self.uuid = uuid
        early, self.early = self.early, []
        for msg in early:
            self.received(msg)

    def received(self, msg) -> None:
        if self.target is None:
            return
        if self.uuid is None:
            self.early.append(msg)
        elif bytes(msg.goal_id.uuid) == self.uuid:
            self.target.append(msg.feedback)


class RosProbe:
    """A node in a private context on ``domain_id``; ``records[topic]`` lists received messages."""

    def __init__(self, domain_id: int, name: str = 'auv_probe'):
        self.context = Context()
        rclpy.init(context=self.context, domain_id=int(domain_id))
        self.node = Node(name, context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.records: dict[str, list] = {}
        self.arrivals: dict[str, list] = {}
        self._publishers = {}
        self._action_clients = {}
        self._feedback: dict[str, _GoalFeedback] = {}

    def subscribe(self, topic: str, msg_type, qos=10, callback: Optional[Callable] = None) -> list:
        """Record every message on ``topic`` (with its wall arrival time in ``arrivals``)."""
        store = self.records.setdefault(topic, [])
        arrivals = self.arrivals.setdefault(topic, [])

        def on_message(msg):
            store.append(msg)
            arrivals.append(time.monotonic())
            if callback is not None:
                callback(msg)

        self.node.create_subscription(msg_type, topic, on_message, qos)
        return store

    def advertise(self, topic: str, msg_type, qos=10, wait: float = 0.0):
        """Create the publisher for ``topic`` now; with ``wait`` (s), spin until one subscriber."""
        if topic not in self._publishers:
            self._publishers[topic] = self.node.create_publisher(msg_type, topic, qos)
        publisher = self._publishers[topic]
        if wait > 0 and not self.spin_until(lambda: publisher.get_subscription_count() > 0, wait):
            raise TimeoutError(f'no subscriber matched {topic} within {wait:g} s')
        return publisher

    def publish(self, topic: str, msg) -> None:
        self.advertise(topic, type(msg)).publish(msg)

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, deadline - time.monotonic())))

    def spin_until(self, predicate: Callable[[], bool], timeout: float) -> bool:
        """Spin until ``predicate()`` is true; False on timeout."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.executor.spin_once(timeout_sec=0.05)
        return True

    def wait_for_service(self, srv_type, name: str, timeout: float) -> bool:
        client = self.node.create_client(srv_type, name)
        try:
            return self.spin_until(client.service_is_ready, timeout)
        finally:
            self.node.destroy_client(client)

    def servers(self, name: str) -> set:
        """
        Return the endpoint ids of the servers of service ``name`` (absolute) in the graph.

        A killed server lingers in the graph until its discovery lease ends (seconds), and a
        client that finds it ready may send a request only it receives: after a restart, wait
        for an id that was not there before the kill.  (DDS names services' request topics
        ``rq/<name>Request``.)
        """
        topic = f'rq{name}Request'
        return {
            bytes(info.endpoint_gid)
            for info in self.node.get_subscriptions_info_by_topic(topic, no_mangle=True)
        }

    def call(
        self,
        srv_type,
        name: str,
        request,
        timeout: float = 30.0,
        wait_service: float = 30.0,
        resend_every: Optional[float] = None,
    ):
        """
        Call a service and return the first response; raises TimeoutError with the reason.

        ``resend_every`` (s) sends the request again while no answer has come, for a server
        that was just restarted: a client finds a service ready as soon as it has matched
        any server, the killed one included while it lingers, and a request sent before the
        new server has matched the client reaches only the dead one.  It also recovers a
        response the middleware dropped: a new client is ready once it has matched the server,
        but the server may not yet have matched the client's response reader, and Fast DDS then
        drops the answer ("failed to send response (timeout)") on a busy machine.  Use it only
        for requests that are safe to repeat.
        """
        if resend_every is not None and not resend_every > 0.0:
            raise ValueError(f'resend_every must be positive, got {resend_every!r}')
        client = self.node.create_client(srv_type, name)
        try:
            if not self.spin_until(client.service_is_ready, wait_service):
                raise TimeoutError(f'service {name} not available after {wait_service:g} s')
            deadline = time.monotonic() + timeout
            futures = []
            while True:
                futures.append(client.call_async(request))
                wait = deadline - time.monotonic()
                if resend_every is not None:
                    wait = min(wait, resend_every)
                if self.spin_until(lambda: any(f.done() for f in futures), max(0.0, wait)):
                    return next(f for f in futures if f.done()).result()
                if time.monotonic() >= deadline:
                    raise TimeoutError(
                        f'service {name} did not answer within {timeout:g} s'
                        f' ({len(futures)} request(s) sent)'
                    )
        finally:
            self.node.destroy_client(client)

    def send_goal(
        self, action_type, name: str, goal, feedback: Optional[list] = None, timeout: float = 30.0
    ):
        """
        Send an action goal; return its goal handle (``accepted`` False: rejected).

        ``feedback``: a list that receives every feedback message.  TimeoutError when the
        server does not appear or answer within ``timeout`` s.
        """
        from rclpy.action import ActionClient

        clients = self._action_clients
        if name not in clients:
            clients[name] = ActionClient(self.node, action_type, name)
            self._feedback[name] = _GoalFeedback()
            self.node.create_subscription(  # matched while the server is awaited
                action_type.Impl.FeedbackMessage,
                f'{name}/_action/feedback',
                self._feedback[name].received,
                FEEDBACK_DEPTH,
            )
        client = clients[name]
        if not self.spin_until(client.server_is_ready, timeout):
            raise TimeoutError(f'action server {name} not available after {timeout:g} s')
        collector = self._feedback[name]
        collector.expect(feedback)
        future = client.send_goal_async(goal)
        if not self.spin_until(future.done, timeout):
            raise TimeoutError(
                f'action server {name} did not answer the goal within {timeout:g} s'
            )
        handle = future.result()
        if handle.accepted:
            collector.accepted(bytes(handle.goal_id.uuid))
        else:
            collector.expect(None)  # nothing to collect
        return handle

    def result(self, goal_handle, timeout: float):
        """Return the (status, result) of an accepted goal; TimeoutError after ``timeout`` s."""
        future = goal_handle.get_result_async()
        if not self.spin_until(future.done, timeout):
            raise TimeoutError(f'no action result within {timeout:g} s')
        answer = future.result()
        return answer.status, answer.result

    def cancel(self, goal_handle, timeout: float = 10.0):
        """Ask to cancel an accepted goal; return the CancelGoal response."""
        future = goal_handle.cancel_goal_async()
        if not self.spin_until(future.done, timeout):
            raise TimeoutError(f'no answer to the cancel within {timeout:g} s')
        return future.result()

    def set_parameters(self, node_name: str, parameters: dict, timeout: float = 10.0):
        """Set parameters on another node; returns the list of SetParametersResult."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        request = SetParameters.Request(
            parameters=[Parameter(k, value=v).to_parameter_msg() for k, v in parameters.items()]
        )
        return self.call(SetParameters, f'/{node_name}/set_parameters', request, timeout).results

    def get_parameters(self, node_name: str, names, timeout: float = 10.0) -> dict:
        """Return another node's parameters ``names`` as {name: Python value}."""
        from rcl_interfaces.srv import GetParameters
        from rclpy.parameter import parameter_value_to_python

        request = GetParameters.Request(names=list(names))
        values = self.call(GetParameters, f'/{node_name}/get_parameters', request, timeout).values
        return {name: parameter_value_to_python(v) for name, v in zip(names, values)}

    def close(self) -> None:
        for client in self._action_clients.values():
            client.destroy()
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
