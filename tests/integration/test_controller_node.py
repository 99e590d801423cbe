"""The controller node as a process: one command per good state, exact values, bad input counted."""

from __future__ import annotations

import contextlib
import math
import time

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from sensor_msgs.msg import JointState

from skyhook_bringup.node_processes import NodeProcess
from skyhook_common import topics
from skyhook_common.ros import DirectReader, ignore, rig_qos
from skyhook_common.stamps import set_stamp, stamp_to_ns
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.controller_core import ControllerCore
from skyhook_controller.delay_queue import DelayConfig
from skyhook_controller.laws import make_law

pytestmark = pytest.mark.integration
H = 1_000_000


@pytest.fixture
def ros_node():
    rclpy.init()
    node = rclpy.create_node('controller_node_test')
    yield node
    node.destroy_node()
    rclpy.shutdown()


class StateDriver:
    """Publishes states and takes the commands that answer them."""

    def __init__(self, node):
        self.node = node
        self.pub = node.create_publisher(JointState, topics.PLANT_STATE, rig_qos())
        self.sub = node.create_subscription(JointState, topics.DAMPER_COMMAND, ignore, rig_qos())
        self.diag_sub = node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, ignore, 10)
        self.reader = DirectReader(node, [self.sub, self.diag_sub])

    def wait_connected(self, timeout_s=20.0):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            # Reliable, 100,000 deep: what is written once the writer has matched the reader
            # reaches it, at worst at the writer's next heartbeat; no settling time needed.
            if self.pub.get_subscription_count() and self.sub.get_publisher_count():
                return
            time.sleep(0.05)
        raise TimeoutError('controller node did not connect')

    def send(self, stamp_ns, position, velocity, names=('wheel', 'body'), frame_id=''):
        msg = JointState()
        msg.header.frame_id = frame_id
        set_stamp(msg.header.stamp, stamp_ns)
        msg.name = list(names)
        msg.position = [float(p) for p in position]
        msg.velocity = [float(v) for v in velocity]
        self.pub.publish(msg)

    def command(self, timeout_s=10.0):
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            msg = self.reader.take(self.sub)
            if msg is not None:
                return msg
            self.reader.wait(0.05)
        raise TimeoutError('no command')

    def diagnostics(self, until, timeout_s=10.0):
        """The first /diagnostics values (key -> value) for which until(values) holds."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            msg = self.reader.take(self.diag_sub)
            if msg is not None:
                values = {kv.key: kv.value for kv in msg.status[0].values}
                if until(values):
                    return values
                continue
            self.reader.wait(0.05)
        raise TimeoutError('no matching diagnostics')


def test_controller_answers_each_good_state_exactly_and_counts_bad_ones(ros_node, tmp_path):
    vehicle = QuarterCarParams(zeta_max=0.2)
    params = {'zeta_max': 0.2, 'tau_s': 0.003, 'delay_applies_to': 'command', 'law': 'skyhook_on_off',
              'diagnostics_period_s': 0.2, 'period_s': 0.001, 'restart_jump_back_s': 0.02}
    reference = ControllerCore(make_law('skyhook_on_off', vehicle), vehicle,
                               DelayConfig(tau_s=0.003, applies_to='command'))
    with NodeProcess('skyhook_controller', 'controller_node', tmp_path / 'controller.log', params) as proc:
        drv = StateDriver(ros_node)
        drv.wait_connected()
        bad = {5: 'nan', 9: 'names', 12: 'lengths', 15: 'duplicate', 18: 'old', 21: 'inf', 23: 'garbage'}
        for k in range(40):
            t = k * H
            x1, x2 = 0.01 * math.sin(0.3 * k), 0.02 * math.cos(0.2 * k)
            v1, v2 = 0.3 * math.cos(0.7 * k), 0.1 * math.sin(0.4 * k + 1)
            kind = bad.get(k)
            if kind == 'nan':
                drv.send(t, (x1, x2), (math.nan, v2))
            elif kind == 'inf':
                drv.send(t, (x1, math.inf), (v1, v2))
            elif kind == 'names':
                drv.send(t, (x1, x2), (v1, v2), names=('body', 'wheel'))
            elif kind == 'lengths':
                drv.send(t, (x1,), (v1, v2))
            elif kind == 'duplicate':
                drv.send((k - 1) * H, (x1, x2), (v1, v2))
            elif kind == 'old':
                drv.send(2 * H, (x1, x2), (v1, v2))
            elif kind == 'garbage':         # bytes that do not decode as a JointState at all
                drv.pub.publish(b'\x00\x01\x00\x00' + b'\xff' * 13)
            if kind is not None:
                continue            # the next good state's answer must be the next command
            # a frame_id takes the deserialize-and-check path: still a good state
            drv.send(t, (x1, x2), (v1, v2), frame_id='rig' if k in (25, 26) else '')
            cmd = drv.command()
            assert stamp_to_ns(cmd.header.stamp) == t
            assert list(cmd.name) == ['suspension_damper']
            assert (cmd.effort[0], cmd.velocity[0]) == reference.step(t, x1, v1, x2, v2)
            if k == 30:             # the same state again (a plant's re-send): same answer
                drv.send(t, (x1, x2), (v1, v2))
                again = drv.command()
                assert (stamp_to_ns(again.header.stamp), again.effort[0], again.velocity[0]) == \
                    (t, cmd.effort[0], cmd.velocity[0])
        # sim time back by more than restart_jump_back_s (the 15 ms above was less): a new run
        fresh = ControllerCore(make_law('skyhook_on_off', vehicle), vehicle,
                               DelayConfig(tau_s=0.003, applies_to='command'))
        for k in range(5):
            drv.send(k * H, (0.001 * k, 0.0), (0.1, 0.2 - 0.1 * k))
            cmd = drv.command()
            assert stamp_to_ns(cmd.header.stamp) == k * H
            assert (cmd.effort[0], cmd.velocity[0]) == fresh.step(k * H, 0.001 * k, 0.1, 0.0, 0.2 - 0.1 * k)
        diag = drv.diagnostics(until=lambda v: v['states_received'] == '46')
        assert proc.stop() == 0, proc.log_text()
    rejected = '/plant/state'
    assert diag[f'rejected {rejected} not_finite'] == '2' and diag[f'rejected {rejected} wrong_names'] == '1'
    assert diag[f'rejected {rejected} wrong_length:position'] == '1'
    assert diag[f'rejected {rejected} stamp_not_increasing'] == '2' and diag['states_rejected'] == '7'
    assert diag[f'rejected {rejected} undecodable'] == '1'
    assert diag['commands_sent'] == '39' and diag['initial_commands_sent'] == '6' and diag['restarts'] == '1'
    assert diag['states_repeated'] == '1'
    assert diag['tau_effective_s'] == '0.003' and diag['queue_depth'] == '3'


@pytest.mark.parametrize('param, value', [('tau_s', -0.01), ('delay_applies_to', 'force'), ('law', 'nope'),
                                          ('zeta_min', 0.5), ('m2', 'heavy'), ('hybrid_alpha', 2.0),
                                          ('min_command_subscribers', -1), ('command_match_timeout_s', 0.0)])
def test_invalid_parameters_exit_non_zero_with_one_line(param, value, tmp_path):
    params = {param: value}
    if param == 'hybrid_alpha':
        params['law'] = 'hybrid'
    proc = NodeProcess('skyhook_controller', 'controller_node', tmp_path / 'controller.log', params)
    code = proc.wait(30)
    proc.stop()
    assert code == 2
    lines = [line for line in proc.log_text().splitlines() if line.strip()]
    assert len(lines) == 1 and f"parameter '{param}'" in lines[0]


@contextlib.contextmanager
def controller_sent_state_0(ros_node, tmp_path, params):
    """A controller process with `params`, connected to a StateDriver that has sent state 0."""
    with NodeProcess('skyhook_controller', 'controller_node', tmp_path / 'controller.log', params) as proc:
        drv = StateDriver(ros_node)
        drv.wait_connected()
        drv.send(0, (0.0, 0.0), (0.1, -0.1))
        yield proc, drv


def test_first_command_waits_until_its_writer_has_matched_min_command_subscribers(ros_node, tmp_path):
    with controller_sent_state_0(ros_node, tmp_path, {'min_command_subscribers': 2, 'tau_s': 0.0}) as (proc, drv):
        with pytest.raises(TimeoutError):
            drv.command(timeout_s=1.0)      # one reader matched of two: state 0 is not answered yet
        second = ros_node.create_subscription(JointState, topics.DAMPER_COMMAND, ignore, rig_qos())
        reader = DirectReader(ros_node, [second])
        assert stamp_to_ns(drv.command().header.stamp) == 0
        deadline = time.monotonic() + 5.0
        while (late := reader.take(second)) is None and time.monotonic() < deadline:
            reader.wait(0.05)
        assert late is not None and stamp_to_ns(late.header.stamp) == 0, 'the reader that came last has it too'
        drv.send(H, (0.0, 0.0), (0.1, -0.1))
        assert stamp_to_ns(drv.command().header.stamp) == H
        assert proc.stop() == 0
    assert 'sending anyway' not in proc.log_text()


def test_first_command_goes_out_anyway_after_command_match_timeout_s(ros_node, tmp_path):
    params = {'min_command_subscribers': 3, 'command_match_timeout_s': 0.5}
    with controller_sent_state_0(ros_node, tmp_path, params) as (proc, drv):
        assert stamp_to_ns(drv.command(timeout_s=5.0).header.stamp) == 0
        assert proc.stop() == 0
    assert '1 of min_command_subscribers = 3 readers of /damper/command matched' in proc.log_text()


@pytest.mark.parametrize('measure_state_age, clock_subscriptions', [(False, 0), (True, 1)])
def test_controller_with_sim_time_subscribes_to_clock_only_to_measure_state_age(
        ros_node, tmp_path, measure_state_age, clock_subscriptions):
    """It takes its time from the state stamps: rclpy's own /clock subscription would only cost a delivery per step."""
    params = {'use_sim_time': True, 'measure_state_age': measure_state_age}
    def controller_endpoints(infos):
        return [info for info in infos if info.node_name == 'controller']

    with NodeProcess('skyhook_controller', 'controller_node', tmp_path / 'controller.log', params) as proc:
        drv = StateDriver(ros_node)
        drv.wait_connected()
        drv.diagnostics(until=lambda values: True)      # up and publishing: its endpoints are announced
        # A node announces its subscriptions in the order it makes (and removes) them: rclpy's
        # /clock subscription is made and dropped before the /plant/state one, the controller's
        # own /clock subscription after it. So once the last expected one is seen, the graph
        # holds all of them: no window of time to wait out.
        last = topics.CLOCK if clock_subscriptions else topics.PLANT_STATE
        deadline = time.monotonic() + 30.0
        while not controller_endpoints(ros_node.get_subscriptions_info_by_topic(last)):
            assert time.monotonic() < deadline, f'the controller never announced its {last} subscription'
            time.sleep(0.05)
        clock_subscribers = controller_endpoints(ros_node.get_subscriptions_info_by_topic(topics.CLOCK))
        assert controller_endpoints(ros_node.get_publishers_info_by_topic(topics.DIAGNOSTICS))
        assert len(clock_subscribers) == clock_subscriptions, proc.log_text()
        assert proc.stop() == 0, proc.log_text()


@pytest.mark.parametrize('every', [True, False], ids=['answer_every_state', 'newest_wins'])
def test_a_burst_of_states_gets_every_answer_in_order_only_when_asked(ros_node, tmp_path, every):
    """1,000 states sent at once, as a bag player bursts: with answer_every_state each gets its
    command (the HIL regression workflow, 0 mismatches against the law); by default the
    newest wins and the rest are counted as superseded."""
    vehicle = QuarterCarParams()
    reference = ControllerCore(make_law('skyhook_on_off', vehicle), vehicle, DelayConfig(tau_s=0.01))
    params = {'tau_s': 0.01, 'answer_every_state': every, 'diagnostics_period_s': 0.2}
    states = [(k * H, (0.01 * math.sin(0.05 * k), 0.02 * math.cos(0.03 * k)),
               (0.3 * math.cos(0.07 * k), 0.1 * math.sin(0.04 * k + 1))) for k in range(1000)]
    with NodeProcess('skyhook_controller', 'controller_node', tmp_path / 'controller.log', params) as proc:
        drv = StateDriver(ros_node)
        drv.wait_connected()
        for stamp, position, velocity in states:
            drv.send(stamp, position, velocity)
        diag = drv.diagnostics(until=lambda v: v['states_received'] == '1000', timeout_s=30.0)
        commands = []
        with contextlib.suppress(TimeoutError):
            while len(commands) < int(diag['commands_sent']):
                commands.append(drv.command(timeout_s=5.0))
        assert proc.stop() == 0, proc.log_text()
    expected = {stamp: reference.step(stamp, x[0], v[0], x[1], v[1]) for stamp, x, v in states}
    got = [(stamp_to_ns(c.header.stamp), (c.effort[0], c.velocity[0])) for c in commands]
    assert [s for s, _ in got] == sorted(s for s, _ in got), 'answers in order'
    assert all(expected[stamp] == answer for stamp, answer in got), 'each answer is the law on its state'
    if every:
        assert len(got) == 1000 and diag['states_superseded'] == '0'
    else:
        assert int(diag['commands_sent']) + int(diag['states_superseded']) == 1000
        assert int(diag['states_superseded']) > 0, 'a burst this size queues behind the newest state'
    assert f'{1000 - len(got)} superseded' in proc.log_text().splitlines()[-1]
