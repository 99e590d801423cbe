"""ObserverProgress: the slowest observer's lag, and observers that stall."""

from __future__ import annotations

from skyhook_common.observer_progress import ObserverProgress

MS = 1_000_000


def test_the_lag_is_that_of_the_slowest_observer():
    progress = ObserverProgress(stall_timeout_s=30.0)
    assert progress.slowest(500 * MS, 0.0) is None and progress.lag_ns(500 * MS, 0.0) == 0
    progress.update('recorder', 400 * MS, 0.0)
    progress.update('analysis', 300 * MS, 0.0)
    assert progress.slowest(500 * MS, 1.0) == ('analysis', 200 * MS)
    progress.update('analysis', 499 * MS, 1.0)
    assert progress.slowest(500 * MS, 1.0) == ('recorder', 100 * MS)
    assert progress.lag_ns(350 * MS, 1.0) == 0     # ahead of t: not behind
    assert progress.names == ['analysis', 'recorder']


def test_an_observer_without_progress_for_the_timeout_is_no_longer_waited_for_until_it_moves():
    progress = ObserverProgress(stall_timeout_s=5.0)
    progress.update('recorder', 100 * MS, 0.0)
    progress.update('analysis', 900 * MS, 0.0)
    progress.update('recorder', 100 * MS, 4.0)     # the same stamp again is no progress
    progress.update('analysis', 950 * MS, 4.0)
    assert progress.slowest(1000 * MS, 4.9) == ('recorder', 900 * MS)
    assert progress.slowest(1000 * MS, 5.1) == ('analysis', 50 * MS)
    assert progress.stalled == ['recorder'] and progress.stalls == 1
    assert progress.slowest(1000 * MS, 6.0) == ('analysis', 50 * MS) and progress.stalls == 1
    progress.update('recorder', 150 * MS, 7.0)     # it moves again: waited for again
    assert progress.slowest(1000 * MS, 7.0) == ('recorder', 850 * MS) and progress.stalled == []


def test_an_observer_level_with_the_plant_never_stalls():
    progress = ObserverProgress(stall_timeout_s=1.0)
    progress.update('recorder', 1000 * MS, 0.0)
    assert progress.slowest(1000 * MS, 60.0) == ('recorder', 0) and progress.stalled == []
