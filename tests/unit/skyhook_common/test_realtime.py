"""Real-time scheduling requests: CPU lists, what is reported, and the fallback's one line."""

from __future__ import annotations

import pytest

from skyhook_common.errors import ParameterError
from skyhook_common.realtime import RealtimeOutcome, RealtimeRequest, apply_realtime, parse_cpus


def test_cpu_lists_in_taskset_form():
    available = {0, 1, 2, 3}
    assert parse_cpus('', available) == ()
    assert parse_cpus('1', available) == (1,)
    assert parse_cpus('0-1, 3', available) == (0, 1, 3)
    assert parse_cpus('3,1-2,1', available) == (1, 2, 3)


@pytest.mark.parametrize('text', ['x', '1-', '2-1', '-1', '4', '0-7'])
def test_a_bad_cpu_list_names_rt_cpus_and_the_cpus_there_are(text):
    with pytest.raises(ParameterError) as err:
        parse_cpus(text, {0, 1, 2, 3})
    assert err.value.name == 'rt_cpus' and '(available: 0,1,2,3)' in str(err.value)


def test_no_request_changes_nothing_and_says_normal_scheduling():
    outcome = apply_realtime(RealtimeRequest())
    assert not outcome.fifo and outcome.warning == '' and outcome.describe() == 'normal scheduling'
    assert outcome.status_values() == [('scheduling', 'normal scheduling'), ('rt_warning', 'none')]


def test_descriptions_and_the_warning_are_single_lines_that_say_what_ran_and_how_to_grant():
    granted = RealtimeOutcome(priority=50, cpus=(1,), memory_locked=True, threads='loop', thread_count=1)
    assert granted.describe() == 'SCHED_FIFO 50 (loop thread), cpus 1, memory locked' and granted.warning == ''
    everyone = RealtimeOutcome(priority=40, threads='process', thread_count=9)
    assert everyone.describe() == 'SCHED_FIFO 40 (9 threads of the process)'
    refused = RealtimeOutcome(problems=['SCHED_FIFO 50 needs CAP_SYS_NICE', 'rt_lock_memory needs X'],
                              grants=['`ulimit -r 50`', '`ulimit -l unlimited`'])
    assert refused.warning == ('real-time scheduling not fully granted (SCHED_FIFO 50 needs CAP_SYS_NICE; '
                               'rt_lock_memory needs X): running with normal scheduling; to grant it: '
                               '`ulimit -r 50`; `ulimit -l unlimited`')
    assert '\n' not in refused.warning


def test_request_from_node_parameters():
    request = RealtimeRequest.from_parameters({'rt_priority': 50, 'rt_cpus': '', 'rt_lock_memory': False,
                                               'rt_threads': 'process'})
    assert request == RealtimeRequest(priority=50, cpus=(), lock_memory=False, threads='process')
    assert request.requested and not RealtimeRequest().requested
