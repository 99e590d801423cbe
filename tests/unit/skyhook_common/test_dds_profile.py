"""The rig's Fast DDS profile: the two periods it sets, and that a user's own profile or middleware wins."""

import xml.etree.ElementTree as ET

import pytest

from skyhook_common import dds_profile

NS = {'p': 'http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles'}


def _seconds(element) -> float:
    return int(element.find('p:sec', NS).text) + int(element.find('p:nanosec', NS).text) * 1e-9


def test_the_profile_sets_the_stated_periods_as_defaults_and_nothing_else():
    root = ET.parse(dds_profile.PROFILE_FILE).getroot()
    assert sorted(child.tag.split('}')[1] for child in root) == ['data_writer', 'participant']
    assert {child.get('is_default_profile') for child in root} == {'true'}
    announcement = root.find('p:participant/p:rtps/p:builtin/p:discovery_config/p:leaseAnnouncement', NS)
    assert _seconds(announcement) == pytest.approx(dds_profile.ANNOUNCEMENT_PERIOD_S)
    assert len(root.find('p:participant/p:rtps/p:builtin/p:discovery_config', NS)) == 1
    heartbeat = root.find('p:data_writer/p:times/p:heartbeatPeriod', NS)
    assert _seconds(heartbeat) == pytest.approx(dds_profile.HEARTBEAT_PERIOD_S)
    assert len(root.find('p:data_writer/p:times', NS)) == 1


@pytest.mark.parametrize('rmw', ['', 'rmw_fastrtps_cpp', 'rmw_fastrtps_dynamic_cpp'])
def test_it_is_applied_under_fast_dds_when_the_user_has_no_profile(tmp_path, rmw):
    environ = {'RMW_IMPLEMENTATION': rmw} if rmw else {}
    assert dds_profile.apply_rig_profile(environ, cwd=tmp_path)
    assert environ['FASTRTPS_DEFAULT_PROFILES_FILE'] == str(dds_profile.PROFILE_FILE)
    assert dds_profile.PROFILE_FILE.is_file()


@pytest.mark.parametrize('environ', [{'FASTRTPS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'},
                                     {'FASTDDS_DEFAULT_PROFILES_FILE': '/etc/mine.xml'},
                                     {'RMW_IMPLEMENTATION': 'rmw_cyclonedds_cpp'}],
                         ids=['fastrtps-variable', 'fastdds-variable', 'cyclonedds'])
def test_a_users_profile_or_another_middleware_is_left_alone(tmp_path, environ):
    before = dict(environ)
    assert not dds_profile.apply_rig_profile(environ, cwd=tmp_path)
    assert environ == before


def test_a_profile_file_in_the_working_directory_is_the_users_choice(tmp_path):
    (tmp_path / dds_profile.WORKING_DIRECTORY_PROFILE).write_text('<profiles/>')
    environ = {}
    assert not dds_profile.apply_rig_profile(environ, cwd=tmp_path)
    assert environ == {}
