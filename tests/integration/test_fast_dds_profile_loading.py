"""The rig's Fast DDS profile as a node loads it: Fast DDS takes it without a word, and says so
when a profile is broken (the user's own here), so the first check can fail."""

from __future__ import annotations

import os

import pytest

from skyhook_bringup.node_processes import NodeProcess
from skyhook_common.dds_profile import PROFILE_VARIABLES
from skyhook_common.errors import EXIT_BAD_PARAMETER

pytestmark = pytest.mark.integration

FAST_DDS_XML_ERRORS = ('XMLPARSER', 'XMLProfileManager')


def _road_node_output(tmp_path, **variables) -> str:
    """A road node's terminal output, up to its refusal of a bad parameter (its participant is made by then)."""
    env = {name: value for name, value in os.environ.items() if name not in PROFILE_VARIABLES} | variables
    proc = NodeProcess('skyhook_plant', 'road_node', tmp_path / 'road.log', {'profile': 'bogus'}, env=env)
    code = proc.wait(60.0)
    proc.stop()
    text = proc.log_text()
    assert code == EXIT_BAD_PARAMETER, text
    return text


def test_a_node_loads_the_rigs_profile_without_a_fast_dds_error(tmp_path):
    text = _road_node_output(tmp_path)
    assert not [word for word in FAST_DDS_XML_ERRORS if word in text], text


def test_a_broken_profile_is_reported_by_fast_dds_in_the_nodes_output(tmp_path):
    broken = tmp_path / 'broken.xml'
    broken.write_text('<profiles')
    text = _road_node_output(tmp_path, FASTRTPS_DEFAULT_PROFILES_FILE=str(broken))
    assert [word for word in FAST_DDS_XML_ERRORS if word in text], text
