"""The sample bag keeps the recorder's log-time rules (docs/recording.md#the-bag)."""

from __future__ import annotations

from pathlib import Path

import pytest
from bag_log_times import log_time_problems

SAMPLE = Path(__file__).resolve().parents[3] / 'bags' / 'paper_sample'

pytestmark = pytest.mark.skipif(not SAMPLE.is_dir(), reason='bags/paper_sample not present')


def test_sample_bag_is_logged_at_the_stamps():
    assert log_time_problems(SAMPLE) == []
