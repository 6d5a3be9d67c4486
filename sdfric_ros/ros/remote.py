"""Talk to a running node over its standard services: parameters and lifecycle (``sdfric param``, ``sdfric lifecycle``).

There is no ``ros2`` CLI on a machine with only the rclpy wheels; these are the
few verbs a user of the nodes needs, on rclpy's own services
(``rcl_interfaces/srv/{Get,Set,List,Describe}Parameters``,
``lifecycle_msgs/srv/{ChangeState,GetState}``).  Each call makes a short-lived
node on its own context in the environment's ROS domain, waits for the service
(``timeout`` seconds) and returns plain Python values; a node that does not
answer is a :class:`~sdfric_ros.core.errors.RuntimeFailure` naming it.
"""

from __future__ import annotations

import os
import time
from typing import Callable

from sdfric_ros.core.diagnostics import from_text
from sdfric_ros.core.errors import RuntimeFailure, UsageError

__all__ = ["TRANSITIONS", "call_until_answered", "list_parameters", "get_parameters", "set_parameter",
           "lifecycle_state", "change_state"]

#: ``sdfric lifecycle NODE TRANSITION``: the transitions a lifecycle node takes from its primary states.
TRANSITIONS = ("configure", "activate", "deactivate", "cleanup", "shutdown")


def _fqn(node: str) -> str:
    return "/" + node.strip().lstrip("/")


class _Session:
    """A short-lived node on its own context, with one client per service, in the environment's domain.

    A freshly matched client can lose its first request's answer (the server may not have matched
    the client's response reader yet: ``service_is_ready`` sees only the request side), so an
    unanswered idempotent request is sent again every ``retry`` seconds until ``timeout``.
    """

    def __init__(self, timeout: float, retry: float = 1.0) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.signals import SignalHandlerOptions
        self.timeout, self.retry = timeout, retry
        self.context = rclpy.Context()
        rclpy.init(context=self.context, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node(f"sdfric_cli_{os.getpid()}", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.clients: dict[str, object] = {}

    def __enter__(self) -> "_Session":
        return self

    def __exit__(self, *exc: object) -> None:
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.shutdown(context=self.context)

    def _client(self, srv_type, name: str):
        client = self.clients.get(name)
        if client is None:
            client = self.clients[name] = self.node.create_client(srv_type, name)
        deadline = time.monotonic() + self.timeout
        while not client.service_is_ready():
            if time.monotonic() > deadline:
                raise RuntimeFailure(f"no service {name} within {self.timeout:g} s: is the node running, in this "
                                     f"ROS_DOMAIN_ID ({os.environ.get('ROS_DOMAIN_ID', '0')})?")
            self.executor.spin_once(timeout_sec=0.05)
        return client

    def call(self, srv_type, name: str, request, *, unanswered=None):
        """The service's answer: :func:`call_until_answered` with this session's timeout and retry."""
        return call_until_answered(self._client(srv_type, name), request,
                                   lambda: self.executor.spin_once(timeout_sec=0.05), timeout=self.timeout,
                                   retry=self.retry, unanswered=unanswered)


def call_until_answered(client, request, spin_once: Callable[[], None], *, timeout: float, retry: float = 1.0,
                        unanswered: Callable[[], object] | None = None):
    """The answer of a ready service client, the request re-sent every ``retry`` seconds until ``timeout``.

    A server may not have matched the client's response reader when the first request arrives (it then
    drops the answer: rmw_fastrtps waits only 100 ms for that match, ``service_is_ready`` sees only the
    request side), so an unanswered request is sent again.  ``unanswered()``, if given, is asked first
    whether the request took effect anyway; its result, if not None, is returned instead of re-sending
    (for requests that must not be repeated blindly).  ``spin_once`` spins the client's executor.
    A :class:`~sdfric_ros.core.errors.RuntimeFailure` when there is no answer by ``timeout``.
    """
    deadline = time.monotonic() + timeout
    while True:
        future = client.call_async(request)
        resend = time.monotonic() + retry
        while not future.done():
            now = time.monotonic()
            if now > deadline:
                raise RuntimeFailure(f"{client.srv_name} did not answer within {timeout:g} s")
            if now > resend:
                break
            spin_once()
        if future.done():
            return future.result()
        client.remove_pending_request(future)
        if unanswered is not None:
            took_effect = unanswered()
            if took_effect is not None:
                return took_effect


def list_parameters(node: str, *, timeout: float = 10.0) -> list[str]:
    """The names of a node's parameters."""
    from rcl_interfaces.srv import ListParameters
    with _Session(timeout) as session:
        result = session.call(ListParameters, f"{_fqn(node)}/list_parameters", ListParameters.Request())
    return sorted(result.result.names)


def get_parameters(node: str, names: list[str], *, timeout: float = 10.0) -> dict[str, object]:
    """The values of some of a node's parameters (None for an undeclared one)."""
    from rcl_interfaces.srv import GetParameters
    from rclpy.parameter import parameter_value_to_python
    with _Session(timeout) as session:
        result = session.call(GetParameters, f"{_fqn(node)}/get_parameters", GetParameters.Request(names=names))
    return {n: parameter_value_to_python(v) for n, v in zip(names, result.values)}


def set_parameter(node: str, name: str, text: str, *, timeout: float = 10.0) -> str:
    """Set one parameter from its text (a YAML scalar; an integer is taken for a double parameter).

    Returns
    -------
    str
        The node's answer: "" when set, else its reason for refusing (the range, read-only...).
    """
    from rcl_interfaces.msg import ParameterType
    from rcl_interfaces.srv import DescribeParameters, SetParameters
    from rclpy.parameter import Parameter
    value = from_text(text)
    if value is None:
        raise UsageError(f"value {text!r} of {name} is empty")
    with _Session(timeout) as session:
        described = session.call(DescribeParameters, f"{_fqn(node)}/describe_parameters",
                                 DescribeParameters.Request(names=[name])).descriptors
        if described and described[0].type == ParameterType.PARAMETER_DOUBLE and isinstance(value, int) \
                and not isinstance(value, bool):
            value = float(value)
        request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
        # setting the same value twice is harmless: the request may be re-sent
        (result,) = session.call(SetParameters, f"{_fqn(node)}/set_parameters", request).results
    return "" if result.successful else (result.reason or "refused")


def lifecycle_state(node: str, *, timeout: float = 10.0) -> str:
    """A lifecycle node's current state (``unconfigured``, ``inactive``, ``active``, ``finalized``...)."""
    from lifecycle_msgs.srv import GetState
    with _Session(timeout) as session:
        return session.call(GetState, f"{_fqn(node)}/get_state", GetState.Request()).current_state.label


def change_state(node: str, transition: str, *, timeout: float = 10.0) -> tuple[bool, str]:
    """Request a transition (:data:`TRANSITIONS`); ``(accepted, state after it)``."""
    from lifecycle_msgs.msg import Transition
    from lifecycle_msgs.srv import ChangeState, GetState
    if transition not in TRANSITIONS:
        raise UsageError(f"transition {transition!r} is not known: allowed {', '.join(TRANSITIONS)}")
    ids = {"configure": Transition.TRANSITION_CONFIGURE, "activate": Transition.TRANSITION_ACTIVATE,
           "deactivate": Transition.TRANSITION_DEACTIVATE, "cleanup": Transition.TRANSITION_CLEANUP}
    with _Session(timeout) as session:
        def state() -> str:
            return session.call(GetState, f"{_fqn(node)}/get_state", GetState.Request()).current_state.label
        before = state()
        if transition == "shutdown":  # from whichever primary state the node is in
            ids["shutdown"] = {"unconfigured": Transition.TRANSITION_UNCONFIGURED_SHUTDOWN,
                               "inactive": Transition.TRANSITION_INACTIVE_SHUTDOWN,
                               "active": Transition.TRANSITION_ACTIVE_SHUTDOWN}.get(before, -1)
        request = ChangeState.Request(transition=Transition(id=ids[transition]))

        def moved():  # an unanswered transition is re-sent only if the state did not change
            return ChangeState.Response(success=True) if state() != before else None
        accepted = session.call(ChangeState, f"{_fqn(node)}/change_state", request, unanswered=moved).success
        return bool(accepted), state()
