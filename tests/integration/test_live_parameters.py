"""Parameters at run time, through the SetParameters service as `ros2 param set` calls it:
refused for a read-only parameter and for an invalid value (the start-up check's line),
applied for a live one: the controller's commands after a tau change, step by step."""

from __future__ import annotations

import json

import pytest
import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from test_controller_node import StateDriver

from skyhook_bringup.node_processes import NodeProcess
from skyhook_common.stamps import stamp_to_ns

pytestmark = pytest.mark.integration
H = 1_000_000


@pytest.fixture
def ros_node():
    rclpy.init()
    node = rclpy.create_node('live_parameters_test')
    client_node = rclpy.create_node('live_parameters_client')
    yield node, client_node
    client_node.destroy_node()
    node.destroy_node()
    rclpy.shutdown()


def set_parameter(client_node, node_name: str, name: str, value):
    """(successful, reason) of one SetParameters call, as `ros2 param set` makes it."""
    client = client_node.create_client(SetParameters, f'/{node_name}/set_parameters')
    assert client.wait_for_service(timeout_sec=30.0), f'no /{node_name}/set_parameters'
    if isinstance(value, float):
        wire = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=value)
    else:
        wire = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=value)
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name=name, value=wire)]))
    rclpy.spin_until_future_complete(client_node, future, timeout_sec=30.0)
    assert future.done(), f'no answer to setting {name}'
    result = future.result().results[0]
    client_node.destroy_client(client)
    return result.successful, result.reason


def state(k: int):
    """State k: its relative velocity v2 - v1 = k mm/s names it in the command that answers it."""
    return (0.001, 0.002), (0.0, 0.001 * k)


def test_read_only_and_invalid_values_are_refused_and_a_live_tau_acts_on_the_next_states(ros_node, tmp_path):
    node, client_node = ros_node
    params = {'tau_s': 0.01, 'delay_applies_to': 'command', 'law': 'skyhook_on_off', 'diagnostics_period_s': 0.2}
    with NodeProcess('skyhook_controller', 'controller_node', tmp_path / 'controller.log', params) as proc:
        drv = StateDriver(node)
        drv.wait_connected()
        answered = {}

        def run(ks):
            for k in ks:
                drv.send(k * H, *state(k))
                cmd = drv.command()
                assert stamp_to_ns(cmd.header.stamp) == k * H
                answered[k] = round(cmd.velocity[0] * 1000)     # the state whose vr the command carries

        run(range(60))
        assert set_parameter(client_node, 'controller', 'period_s', 0.002) == \
            (False, 'Trying to set a read-only parameter: period_s.')
        ok, reason = set_parameter(client_node, 'controller', 'tau_s', -1.0)
        assert not ok and reason == "parameter 'tau_s' = -1.0 is invalid: must be >= 0"     # as at start-up
        ok, reason = set_parameter(client_node, 'controller', 'initial_command', 'bogus')
        assert not ok and reason.startswith("parameter 'initial_command' = 'bogus' is invalid: must be one of")
        assert set_parameter(client_node, 'controller', 'tau_s', 0.02) == (True, '')
        run(range(60, 120))
        diag = drv.diagnostics(until=lambda v: v['states_received'] == '120')
        assert proc.stop() == 0, proc.log_text()
    assert all(answered[k] == k - 10 for k in range(10, 70)), answered     # tau 10 ms, the entries in flight too
    assert all(answered[k] == 59 for k in range(70, 80)), answered         # held until the first new one is due
    assert all(answered[k] == k - 20 for k in range(80, 120)), answered    # tau 20 ms from state 60 on
    assert diag['tau_effective_s'] == '0.02'
    assert diag['live_changes'] == 'tau_s = 0.02 from the state after t = 0.059000 s'
    assert json.loads(diag['live_changes_json']) == [{'from_ns': 60 * H, 'values': {'tau_s': 0.02}}]
    assert 'live change: tau_s = 0.02' in proc.log_text()
