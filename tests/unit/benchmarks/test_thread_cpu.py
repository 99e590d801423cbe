"""The benchmarks' per-thread CPU accounting (benchmarks/thread_cpu.py) against known work."""

import subprocess
import sys
import time
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[3] / 'benchmarks'))
from thread_cpu import ThreadCpuSampler, steal_share, thread_class  # noqa: E402


def test_thread_classes_follow_fast_dds_thread_names():
    assert thread_class('dds.shm.7413', 'plant_node') == 'DDS receive'
    assert thread_class('dds.udp.7412', 'plant_node') == 'DDS receive'
    assert thread_class('dds.ev.0', 'plant_node') == 'DDS events'
    assert thread_class('plant_node', 'plant_node') == 'main'
    assert thread_class('averaging_0', 'analysis_node') == 'other'


def test_steal_share_is_the_stolen_part_of_the_elapsed_ticks():
    assert steal_share((1000, 10), (1400, 110)) == 0.25
    assert steal_share((1000, 10), (1000, 10)) == 0.0


SPIN_THEN_IDLE = """
import time
end = time.process_time() + {busy_s}
while time.process_time() < end:
    pass
print('spun', flush=True)
time.sleep(0.6)
"""


@pytest.mark.timing
def test_a_busy_process_is_counted_and_its_idle_time_is_not():
    busy_s = 0.5
    with ThreadCpuSampler(period_s=0.02) as sampler:
        child = subprocess.Popen([sys.executable, '-c', SPIN_THEN_IDLE.format(busy_s=busy_s)],
                                 stdout=subprocess.PIPE, text=True)
        sampler.watch('child', child.pid)
        start = time.monotonic()
        assert child.stdout.readline().strip() == 'spun'
        spun = time.monotonic()
        time.sleep(0.1)            # a reading after the spin
        idle_from = time.monotonic()
        time.sleep(0.4)
        idle_to = time.monotonic()
        child.wait()
    _seconds, busy = sampler.window(start, idle_from)
    _seconds, idle = sampler.window(idle_from, idle_to)
    assert busy_s * 0.9 <= busy['child']['main'] <= busy_s + 0.2, (busy, spun - start)
    assert sum(idle['child'].values()) <= 0.02, idle
