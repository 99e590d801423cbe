"""Reads other nodes' ROS parameters without blocking the caller's loop (rclpy).

The analysis node must keep draining its subscriptions while it asks the plant and the
controller for their parameters, so the queries run on a hidden helper node
(`_<name>_parameter_client`) with its own executor, advanced by `poll()` from the
caller's loop. Two ways in: the nodes' parameter services (list, then get), and
/parameter_events, where a node announces each parameter as it declares it: that covers
a node started after the analysis and gone again before its services were discovered
(service discovery takes a few seconds; a passive plant can finish a short run sooner).
"""

from __future__ import annotations

from rcl_interfaces.msg import ParameterEvent
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from rclpy.qos import qos_profile_parameter_events


class _Remote:
    def __init__(self, helper, name: str):
        self.name = name
        self.client = AsyncParameterClient(helper, name)
        self.future = None
        self.names: list[str] = []
        self.stage = 'waiting'
        self.values: dict | None = None

    def advance(self) -> None:
        if self.stage == 'waiting':
            if self.client.services_are_ready():
                self.future = self.client.list_parameters()
                self.stage = 'listing'
        elif self.stage == 'listing' and self.future.done():
            names = list(self.future.result().result.names)
            self.future = self.client.get_parameters(names)
            self.names = names
            self.stage = 'getting'
        elif self.stage == 'getting' and self.future.done():
            values = self.future.result().values
            self.values = {n: parameter_value_to_python(v) for n, v in zip(self.names, values)}
            self.stage = 'done'


class ParameterFetcher:
    """Fetches every parameter of the named nodes.

    Args:
        node: the caller's node (its context and name are used for the helper node).
        node_names: remote node names: relative ones ('plant') in the caller's namespace
            (a rig in /rig1 asks /rig1/plant), absolute ones ('/rig/controller') as given.
    """

    def __init__(self, node, node_names):
        # No global arguments: a `__node:=` remap of the process must not rename the helper too.
        self._helper = Node('_' + node.get_name() + '_parameter_client', context=node.context,
                            start_parameter_services=False, use_global_arguments=False)
        self._executor = SingleThreadedExecutor(context=node.context)
        self._executor.add_node(self._helper)
        self._namespace = node.get_namespace().rstrip('/')
        self._remotes = {name: _Remote(self._helper, self._qualified(name)) for name in node_names}
        self._announced = {self._qualified(name): {} for name in node_names}
        self._events = self._helper.create_subscription(ParameterEvent, '/parameter_events', self._on_event,
                                                        qos_profile_parameter_events)

    def _on_event(self, event) -> None:
        values = self._announced.get(event.node)
        if values is None:
            return
        for parameter in list(event.new_parameters) + list(event.changed_parameters):
            values[parameter.name] = parameter_value_to_python(parameter.value)

    def poll(self) -> None:
        """Advance every query by what is ready now (never blocks for long)."""
        for _ in range(8):
            self._executor.spin_once(timeout_sec=0.0)
        for remote in self._remotes.values():
            remote.advance()

    def result(self, name: str) -> dict | None:
        """name -> value of that node's parameters, once fetched, else None."""
        return self._remotes[name].values

    def announced(self, name: str) -> dict:
        """What that node announced on /parameter_events since the fetcher started (complete
        only for a node that started afterwards and has finished its start-up)."""
        return dict(self._announced[self._qualified(name)])

    def close(self) -> None:
        self._executor.remove_node(self._helper)
        self._executor.shutdown(timeout_sec=0.5)
        self._helper.destroy_node()

    def _qualified(self, name: str) -> str:
        """The fully qualified name of node `name` (relative: in the caller's namespace)."""
        return name if name.startswith('/') else f'{self._namespace}/{name}'
