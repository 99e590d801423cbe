"""Shared pytest set-up: every test run gets its own ROS domain, discovery stays on this host."""

from __future__ import annotations

import os

import pytest

# Tests must never reach another host, and parallel runs must not see each other.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')

_DOMAIN_LOCK = None


def pytest_configure(config):
    """Claim a ROS_DOMAIN_ID no other test run on this machine holds, for the whole run."""
    global _DOMAIN_LOCK
    from skyhook_bringup.node_processes import TEST_DOMAIN_IDS, claim_domain_id
    domain_id, _DOMAIN_LOCK = claim_domain_id(TEST_DOMAIN_IDS)
    os.environ['ROS_DOMAIN_ID'] = str(domain_id)


@pytest.fixture(scope='session')
def ros_domain_id() -> int:
    """The ROS_DOMAIN_ID this test run owns."""
    return int(os.environ['ROS_DOMAIN_ID'])


@pytest.fixture(autouse=True)
def _stop_leftover_node_processes(monkeypatch):
    """Stop every node process a test started, also when the test failed before stopping it."""
    from skyhook_bringup.node_processes import NodeProcess

    started = []
    original_init = NodeProcess.__init__

    def tracking_init(self, *args, **kwargs):
        original_init(self, *args, **kwargs)
        started.append(self)

    monkeypatch.setattr(NodeProcess, '__init__', tracking_init)
    yield
    for process in started:
        if process.returncode is None:
            process.stop(grace_s=2.0)
