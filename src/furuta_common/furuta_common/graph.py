"""A client of the node graph, for scenario players, tools and tests.

It owns its rclpy context (so a process can hold several, on different
domains, and a test never leaks state into the next), a node and a
single-threaded executor that is spun only inside its own methods.
"""
from __future__ import annotations

import time
from typing import Any, Callable, Mapping, Optional, Sequence

import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterValue, SetParametersResult
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import QoSProfile

from .param_values import to_python
from .processes import discovery_range, restrict_discovery
from .qos import CONTROL_QOS


class GraphError(RuntimeError):
    """A graph operation did not complete (timeout, missing node or service)."""


class GraphClient:
    """A node of its own on the graph, with blocking helpers.

    Parameters
    ----------
    name : str
        Node name.
    domain_id : int, optional
        ROS domain; the environment's ROS_DOMAIN_ID if omitted.
    use_sim_time : bool, keyword-only
        Follow /clock for the node's clock.
    """

    def __init__(self, name: str = "furuta_graph_client", domain_id: Optional[int] = None, *,
                 use_sim_time: bool = False) -> None:
        restrict_discovery(discovery_range())     # this host only unless widened
        self.context = Context()
        kwargs: dict[str, Any] = {"context": self.context}
        if domain_id is not None:
            kwargs["domain_id"] = domain_id
        rclpy.init(**kwargs)
        self.node = rclpy.create_node(name, context=self.context, parameter_overrides=[
            Parameter("use_sim_time", Parameter.Type.BOOL, use_sim_time)])
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self._param_clients: dict[str, AsyncParameterClient] = {}
        #: Called at every spin of every wait; raises GraphError to end it (a
        #: runner's check that its node processes are alive).
        self.watch: Optional[Callable[[], None]] = None

    def close(self) -> None:
        """Destroy the node and shut the context down."""
        try:
            self.executor.shutdown()
            self.node.destroy_node()
        finally:
            rclpy.try_shutdown(context=self.context)

    def __enter__(self) -> "GraphClient":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------- spinning
    def spin_for(self, seconds: float) -> None:
        """Process callbacks for ``seconds`` of wall time."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            if self.watch is not None:
                self.watch()
            self.executor.spin_once(timeout_sec=min(0.01, max(0.0, deadline - time.monotonic())))

    def wait_for(self, predicate: Callable[[], bool], timeout_s: float, what: str = "") -> None:
        """Spin until ``predicate()`` holds; :class:`GraphError` after ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while not predicate():
            if self.watch is not None:
                self.watch()
            if time.monotonic() > deadline:
                raise GraphError(f"timed out after {timeout_s} s waiting for {what or predicate}")
            self.executor.spin_once(timeout_sec=0.01)

    def settle(self, min_s: float = 0.5, quiet_s: float = 1.0, max_s: float = 10.0) -> None:
        """Spin until another node is seen (at most ``max_s``), at least ``min_s``, and
        until the nodes and topics seen have not changed for ``quiet_s``: discovery of a
        fresh process takes from a tenth of a second to seconds on a loaded machine."""
        start = time.monotonic()
        mine = (self.node.get_name(), self.node.get_namespace())

        def others() -> bool:
            return any(n != mine for n in self.node.get_node_names_and_namespaces())
        while not others() and time.monotonic() - start < max_s:
            self.spin_for(0.05)
        seen, since = None, time.monotonic()
        while time.monotonic() - start < max_s:
            self.spin_for(0.05)
            now = time.monotonic()
            graph = (tuple(self.node.get_node_names_and_namespaces()),
                     tuple((n, tuple(t)) for n, t in self.node.get_topic_names_and_types()))
            if graph != seen:
                seen, since = graph, now
            elif now - start >= min_s and now - since >= quiet_s:
                return

    # ------------------------------------------------------------------ topics
    def collect(self, msg_type: type, topic: str, qos: QoSProfile = CONTROL_QOS) -> list:
        """Subscribe to ``topic`` and return the list its messages are appended to."""
        received: list = []
        self.node.create_subscription(msg_type, topic, received.append, qos)
        return received

    def publisher(self, msg_type: type, topic: str, qos: QoSProfile = CONTROL_QOS):
        """A publisher on ``topic``."""
        return self.node.create_publisher(msg_type, topic, qos)

    def wait_for_nodes(self, names: list[str], timeout_s: float = 20.0, *,
                       unless: Optional[Callable[[], bool]] = None) -> None:
        """Wait until every node in ``names`` is on the graph, or ``unless()`` holds (the
        processes meant to bring them have died: the caller says why)."""
        def present() -> bool:
            if unless is not None and unless():
                return True
            on_graph = {n for n, _ in self.node.get_node_names_and_namespaces()}
            return all(n in on_graph for n in names)
        self.wait_for(present, timeout_s, f"nodes {names}")

    # -------------------------------------------------------------- parameters
    def _client(self, node: str, timeout_s: float = 10.0) -> AsyncParameterClient:
        if node not in self._param_clients:
            self._param_clients[node] = AsyncParameterClient(self.node, node)
        client = self._param_clients[node]
        if not client.wait_for_services(timeout_sec=timeout_s):
            raise GraphError(f"parameter services of {node} are not available")
        return client

    def _wait_future(self, future, timeout_s: float, what: str):
        self.wait_for(future.done, timeout_s, what)
        return future.result()

    def set_parameters(self, node: str, values: Mapping[str, Any], *, atomically: bool = True,
                       timeout_s: float = 10.0) -> tuple[bool, str]:
        """Set parameters of ``node`` through its standard services.

        Returns
        -------
        (bool, str)
            Whether the change was accepted, and the node's reason if not.
        """
        client = self._client(node)
        params = [Parameter(name, value=_ros_value(value)) for name, value in values.items()]
        if atomically:
            future = client.set_parameters_atomically(params)
            response = self._wait_future(future, timeout_s, f"set_parameters on {node}")
            result = response.result
            return bool(result.successful), str(result.reason)
        future = client.set_parameters(params)
        response = self._wait_future(future, timeout_s, f"set_parameters on {node}")
        failed = [r.reason for r in response.results if not r.successful]
        return not failed, "; ".join(failed)

    def get_parameters(self, node: str, names: list[str], timeout_s: float = 10.0) -> dict:
        """Current values of ``names`` on ``node``."""
        client = self._client(node)
        response = self._wait_future(client.get_parameters(names), timeout_s,
                                     f"get_parameters on {node}")
        return {n: to_python(v) for n, v in zip(names, response.values)}

    def list_parameters(self, node: str, prefixes: Sequence[str] = (),
                        timeout_s: float = 10.0) -> list[str]:
        """The names of ``node``'s parameters (under ``prefixes`` if given), sorted."""
        future = self._client(node, timeout_s).list_parameters(list(prefixes), 0)
        response = self._wait_future(future, timeout_s, f"list_parameters on {node}")
        return sorted(response.result.names)

    def describe_parameters(self, node: str, names: Sequence[str],
                            timeout_s: float = 10.0) -> list[ParameterDescriptor]:
        """The descriptors of ``names`` on ``node`` (type, description, ranges, read-only).

        Raises
        ------
        GraphError
            If the node declares none of them (rclpy's service answers nothing).
        """
        future = self._client(node).describe_parameters(list(names))
        response = self._wait_future(future, timeout_s, f"describe_parameters on {node}")
        if len(response.descriptors) != len(names):
            raise GraphError(f"{node} does not describe {', '.join(names)}")
        return list(response.descriptors)

    def parameter_values(self, node: str, names: Sequence[str],
                         timeout_s: float = 10.0) -> list[ParameterValue]:
        """The typed values of ``names`` on ``node`` (type NOT_SET: not declared)."""
        future = self._client(node).get_parameters(list(names))
        response = self._wait_future(future, timeout_s, f"get_parameters on {node}")
        return list(response.values)

    def set_each(self, node: str, params: Sequence[Parameter],
                 timeout_s: float = 10.0) -> list[SetParametersResult]:
        """Set ``params`` on ``node`` one by one (each accepted or refused on its own)."""
        future = self._client(node).set_parameters(list(params))
        response = self._wait_future(future, timeout_s, f"set_parameters on {node}")
        return list(response.results)

    def node_names(self, *, hidden: bool = False) -> list[str]:
        """The fully qualified names of the nodes on the graph (``/ns/name``), sorted."""
        names = set()
        for name, namespace in self.node.get_node_names_and_namespaces():
            if name.startswith("_") and not hidden:
                continue
            names.add(namespace.rstrip("/") + "/" + name)
        return sorted(names)

    def call(self, srv_type: type, service: str, request: Any = None, timeout_s: float = 10.0):
        """Call a service and return its response."""
        client = self.node.create_client(srv_type, service)
        try:
            if not client.wait_for_service(timeout_sec=timeout_s):
                raise GraphError(f"service {service} is not available")
            future = client.call_async(request if request is not None else srv_type.Request())
            return self._wait_future(future, timeout_s, f"call {service}")
        finally:
            self.node.destroy_client(client)


def _ros_value(value: Any) -> Any:
    if isinstance(value, tuple):
        return list(value)
    if isinstance(value, list) and value and all(isinstance(v, (int, float)) for v in value):
        return [float(v) for v in value]
    return value
