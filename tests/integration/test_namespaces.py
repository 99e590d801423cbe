"""Two rigs in one domain, in namespaces /rig1 and /rig2: each runs as if it were alone.

Both lockstep rigs (recorder, controller, analysis, road, plant) run at once with
different delays (tau 10 ms and 20 ms), so a message of one rig reaching the other would
show as a rejected stamp, a changed command or a state off its replica. Each rig's bag
holds its resolved names (/rig1/plant/state, /rig1/clock), is read by its rig names, and
its states and commands equal the offline replica of its own configuration to the bit.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from launcher_process import LauncherProcess
from recording_helpers import analyse_replayed_bag, tool
from rig_fixture import Rig

from skyhook_analysis.numerics.replica import setup_from_parameters
from skyhook_common.topics import CLOCK, DAMPER_COMMAND, DIAGNOSTICS, PLANT_STATE, in_namespace
from skyhook_plant.road import profile_from_parameters
from skyhook_recording import BagReader

pytestmark = pytest.mark.integration

DURATION_S = 2.0
STEPS = round(DURATION_S * 1000)
ROAD = {'profile': 'harmonic', 'harmonic.freq_hz': 2.0, 'harmonic.amplitude_m': 0.01,
        'harmonic.duration_s': DURATION_S, 'use_sim_time': True}
TAU_S = {'/rig1': 0.01, '/rig2': 0.02}


def controller(namespace: str) -> dict:
    return {'tau_s': TAU_S[namespace], 'delay_applies_to': 'relative_velocity', 'use_sim_time': True}


@pytest.fixture(scope='module')
def two_rigs(tmp_path_factory):
    """Both rigs run to their end; per namespace: (rig, plant summary, analysis.json, logs)."""
    root = tmp_path_factory.mktemp('namespaces')
    rigs = {}
    try:
        for namespace in TAU_S:
            logs = root / namespace.strip('/')
            rigs[namespace] = Rig(logs, {'road': ROAD, 'plant': {'damper_mode': 'force'},
                                         'controller': controller(namespace),
                                         'analysis': {'report_dir': str(logs / 'report'),
                                                      'control_rate_divisors': [1]}},
                                  record=True, with_analysis=True, namespace=namespace)
        for rig in rigs.values():
            rig.start()
        for rig in rigs.values():
            assert rig.wait_for_plant(180.0) == 0, rig.tail()
        for rig in rigs.values():   # the analysis ends by itself once its plant has gone
            assert rig['analysis'].wait(180.0) == 0, rig.tail()
        results = {}
        for namespace, rig in rigs.items():
            summary = rig.summary()
            logs = {name: rig[name].log_text() for name in rig.node_names}
            codes = rig.stop()
            assert set(codes.values()) == {0}, (namespace, codes, rig.tail())
            analysis = json.loads((rig.logs / 'report' / 'analysis.json').read_text())
            results[namespace] = (rig, summary, analysis, logs)
        return results
    finally:
        for rig in rigs.values():
            rig.stop()


def test_each_rig_ends_cleanly_without_a_rejected_message(two_rigs):
    for namespace, (_, summary, analysis, logs) in two_rigs.items():
        assert summary['rejected'] == 0 and summary['steps'] == STEPS, (namespace, summary)
        assert analysis['rejected'] == 0, (namespace, analysis['rejected'])
        assert analysis['received'][PLANT_STATE] == STEPS + 1, (namespace, analysis['received'])
        assert ' 0 rejected' in logs['controller'].splitlines()[-1], logs['controller'][-1000:]


def test_the_analysis_asks_its_own_rigs_nodes_for_their_parameters(two_rigs):
    for namespace, (_, _, analysis, logs) in two_rigs.items():
        assert 'parameters from nodes' in logs['analysis'], logs['analysis'][-2000:]
        assert analysis['delay']['configured_s'] == TAU_S[namespace], analysis['delay']
        assert analysis['delay']['realized_s'] == pytest.approx(TAU_S[namespace], abs=1e-3), analysis['delay']


def test_each_bag_holds_the_resolved_names_and_reads_by_rig_names(two_rigs):
    for namespace, (rig, _, _, _) in two_rigs.items():
        with BagReader(rig.bag, rig_names=False) as stored:
            names = set(stored.topics)
        assert {in_namespace(t, namespace) for t in (CLOCK, PLANT_STATE, DAMPER_COMMAND, DIAGNOSTICS)} <= names
        assert not {CLOCK, PLANT_STATE, DAMPER_COMMAND} & names, names
        with BagReader(rig.bag) as reader:
            assert reader.rig_namespace == namespace
            assert reader.topics[PLANT_STATE].message_count == STEPS + 1
        info = tool('bag_info', str(rig.bag))
        assert info.returncode == 0 and f'rig:        {namespace}' in info.stdout, info.stdout + info.stderr


def recorded(bag, topic):
    """{stamp ns: values} of a JointState topic in the bag (by its rig name)."""
    from skyhook_common.stamps import stamp_to_ns
    with BagReader(bag) as reader:
        out = {}
        for m in reader.messages([topic]):
            msg = reader.decode(m)
            values = (msg.position[0], msg.velocity[0], msg.position[1], msg.velocity[1]) if topic == PLANT_STATE \
                else (msg.effort[0], msg.velocity[0])
            out.setdefault(stamp_to_ns(msg.header.stamp), values)
        return out


def test_each_rigs_states_and_commands_are_the_replica_of_its_own_configuration(two_rigs):
    profile = profile_from_parameters(ROAD)
    sims = {}
    for namespace, (rig, _, _, _) in two_rigs.items():
        sim = sims[namespace] = setup_from_parameters({'damper_mode': 'force', **controller(namespace)}).simulate(
            profile, DURATION_S)
        states, commands = recorded(rig.bag, PLANT_STATE), recorded(rig.bag, DAMPER_COMMAND)
        assert sorted(states) == [k * 1_000_000 for k in range(STEPS + 1)]
        assert np.array_equal(np.array([states[k * 1_000_000] for k in range(STEPS + 1)]), sim.states), namespace
        assert np.array_equal(np.array([commands[k * 1_000_000] for k in range(STEPS)]), sim.commands), namespace
    assert not np.array_equal(sims['/rig1'].states, sims['/rig2'].states), 'the two configurations must differ'


def test_compare_commands_reads_the_namespaced_bags(two_rigs):
    bag1, bag2 = (two_rigs[namespace][0].bag for namespace in TAU_S)
    same = tool('bag_compare', str(bag1), str(bag1))
    assert same.returncode == 0 and ' 0 mismatched' in same.stdout, same.stdout + same.stderr
    other = tool('bag_compare', str(bag1), str(bag2))
    assert other.returncode == 1, other.stdout + other.stderr


def test_two_launchers_in_two_namespaces_of_one_domain_each_run_their_own_rig(tmp_path):
    """`--namespace`: both launches exit 0, each analysis measured its own rig (its tau, nothing
    rejected), each bag holds its namespace's names, and a bag fed to a fresh analysis (in the
    root namespace) gives the live run's table."""
    launchers = {namespace: LauncherProcess(tmp_path / namespace.strip('/'), '--namespace', namespace,
                                            '--tau-s', str(TAU_S[namespace]), '--freqs-hz', '2.0', '--dwell-s', '5')
                 for namespace in TAU_S}
    codes = {namespace: launcher.finish(timeout_s=400.0) for namespace, launcher in launchers.items()}
    assert set(codes.values()) == {0}, {n: (c, launchers[n].stderr[-3000:]) for n, c in codes.items()}
    for namespace, launcher in launchers.items():
        assert f'namespace {namespace}' in launcher.stderr
        analysis = json.loads((launcher.out / 'analysis.json').read_text())
        assert analysis['rejected'] == 0, (namespace, analysis['rejected'])
        assert analysis['configuration']['parameters']['controller']['tau_s'] == TAU_S[namespace]
        assert analysis['delay']['realized_s'] == pytest.approx(TAU_S[namespace], abs=1e-3), analysis['delay']
        with BagReader(launcher.out / 'bag', rig_names=False) as stored:
            assert in_namespace(PLANT_STATE, namespace) in stored.topics and PLANT_STATE not in stored.topics
        params = (launcher.out / 'params.yaml').read_text()
        assert f'{namespace}/plant:' in params and '\nplant:' not in params
    live = json.loads((launchers['/rig2'].out / 'analysis.json').read_text())
    replayed = analyse_replayed_bag(launchers['/rig2'].out / 'bag', tmp_path / 'replayed')
    assert replayed['configuration']['source'] == 'topic'
    keys = ('freq_hz', 'peak_ratio', 'harmonic_ratio', 'harmonic_phase_rad', 'steady', 'replica_peak_ratio')
    assert [{k: d[k] for k in keys} for d in replayed['dwells']] == [{k: d[k] for k in keys} for d in live['dwells']]
