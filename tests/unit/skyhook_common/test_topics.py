"""The topic contract's names: relative in a node namespace, /clock absolute, a bag's rig namespaces."""

import pytest

from skyhook_common import topics


def test_rig_topics_are_created_relative_and_the_clock_absolute():
    assert topics.relative(topics.PLANT_STATE) == 'plant/state'
    assert topics.relative(topics.DIAGNOSTICS) == 'diagnostics'
    assert topics.relative(topics.OBSERVER_PROGRESS) == 'rig/observer_progress'
    assert topics.relative(topics.CLOCK) == '/clock'
    assert topics.relative('/replayed/state') == '/replayed/state', 'not a rig topic: as given'
    assert all(not topics.relative(t).startswith('/') for t in topics.RIG_TOPICS)


@pytest.mark.parametrize('given, expected', [('', ''), ('/', ''), ('rig1', '/rig1'), ('/rig1/', '/rig1'),
                                             ('/a/b', '/a/b')])
def test_namespaces_are_normalized(given, expected):
    assert topics.normalize_namespace(given) == expected


def test_a_rig_topic_in_a_namespace_is_its_resolved_name():
    assert topics.in_namespace(topics.PLANT_STATE, '/rig1') == '/rig1/plant/state'
    assert topics.in_namespace(topics.CLOCK, 'rig1') == '/rig1/clock', 'the launchers remap /clock inside it'
    assert topics.in_namespace(topics.PLANT_STATE, '') == topics.PLANT_STATE
    assert topics.in_namespace('/rosout', '/rig1') == '/rosout'


def test_the_rig_namespaces_of_a_bags_topics():
    assert topics.rig_namespaces(['/clock', '/plant/state', '/diagnostics']) == ['']
    assert topics.rig_namespaces(['/rig1/clock', '/rig1/plant/state', '/rig1/damper/command']) == ['/rig1']
    assert topics.rig_namespaces(['/rig2/plant/state', '/rig1/plant/state', '/a/b/damper/command']) == \
        ['/a/b', '/rig1', '/rig2']
    assert topics.rig_namespaces(['/rosout', '/analysis/ride']) == []
