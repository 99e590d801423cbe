"""The Foxglove layout (skyhook_bringup/config/foxglove_layout.json) shows what the rig records.

Every message path of the layout names a rig topic (the recorder's topic list), a field of
that topic's message definition (the Jazzy type store of rosbags, not a list written
here) and, on the rig's JointState topics, an index within the topic's canonical layout
(topics.JOINT_STATE_LAYOUTS, TRANSMISSIBILITY_FIELDS, RIDE_FIELDS). The plots the docs
promise are there at the indices topics.py gives, and the sample bag holds the topics and
the values the layout reads.
"""

from __future__ import annotations

import ast
import json
import math
import re
from fnmatch import fnmatch
from pathlib import Path

import pytest
from rosbags.typesys import Stores, get_typestore
from rosbags.typesys.base import Nodetype

from skyhook_common import topics
from skyhook_recording import BagReader
from skyhook_recording.config import RIG_TOPIC_TYPES

ROOT = Path(__file__).resolve().parents[3]
PACKAGE = ROOT / 'ros2_ws' / 'src' / 'skyhook_bringup'
LAYOUT = PACKAGE / 'config' / 'foxglove_layout.json'
SAMPLE = ROOT / 'bags' / 'paper_sample'
STORE = get_typestore(Stores.ROS2_JAZZY)
NUMERIC = {'bool', 'byte', 'char', 'int8', 'uint8', 'int16', 'uint16', 'int32', 'uint32', 'int64', 'uint64',
           'float32', 'float64'}
# Published by the analysis node, which the sample's rig does not run (scripts/record_sample_bag.py).
ANALYSIS_TOPICS = {topics.ANALYSIS_TRANSMISSIBILITY, topics.ANALYSIS_RIDE, topics.RIG_CONFIGURATION}
SEGMENT = re.compile(r'(?P<field>[A-Za-z_]\w*)(?:\[(?P<index>-?\d+)\])?')


def load_layout(path: Path = LAYOUT) -> dict:
    return json.loads(path.read_text(encoding='utf-8'))


def panel_type(panel_id: str) -> str:
    return panel_id.split('!', 1)[0]


def message_paths(layout: dict) -> list[tuple[str, str, bool]]:
    """(panel id, message path, plotted) for every message path of the layout's panels.

    Raises AssertionError for a panel type this collector does not know, so a new kind of
    panel cannot slip its paths past the checks.
    """
    found = []
    for panel_id, config in layout['configById'].items():
        kind = panel_type(panel_id)
        if kind in ('Plot', 'StateTransitions'):
            for series in config['paths']:
                try:
                    float(series['value'])       # a Plot reference line, not a path
                except ValueError:
                    found.append((panel_id, series['value'], True))
            if config.get('xAxisVal') in ('custom', 'currentCustom'):
                found.append((panel_id, config['xAxisPath']['value'], True))
        elif kind in ('RawMessages', 'Table'):
            found.append((panel_id, config['topicPath'], False))
            if config.get('diffEnabled'):
                found.append((panel_id, config['diffTopicPath'], False))
        elif kind in ('DiagnosticSummary', 'DiagnosticStatusPanel'):
            found.append((panel_id, config['topicToRender'], False))
        else:
            raise AssertionError(f'{panel_id}: panel type {kind!r} unknown to this test: teach message_paths '
                                 f'where its message paths are')
    return found


def canonical_lengths(topic: str) -> dict[str, int] | None:
    """{field: values per message} of a rig JointState topic (a field not listed is empty)."""
    if topic in topics.JOINT_STATE_LAYOUTS:
        names, fields, counts = topics.JOINT_STATE_LAYOUTS[topic]
        return {'name': len(names), **dict(zip(fields, counts))}
    names = {topics.ANALYSIS_TRANSMISSIBILITY: topics.TRANSMISSIBILITY_FIELDS,
             topics.ANALYSIS_RIDE: topics.RIDE_FIELDS}.get(topic)
    return None if names is None else {'name': len(names), 'position': len(names)}


def parse(path: str) -> tuple[str, list[tuple[str, int | None]]]:
    """'/topic.field[index].field' -> (topic, [(field, index or None), ...]); plain paths only."""
    topic, _, rest = path.partition('.')
    assert re.fullmatch(r'(/[A-Za-z_]\w*)+', topic), f'{path}: {topic!r} is not an absolute topic name'
    segments = []
    for part in rest.split('.') if rest else []:
        match = SEGMENT.fullmatch(part)
        assert match, f'{path}: {part!r} is not a field with an optional integer index (filters, slices and ' \
                      f'variables are not used by the rig layout)'
        index = match['index']
        segments.append((match['field'], None if index is None else int(index)))
    return topic, segments


def check_path(path: str, plotted: bool) -> str:
    """Check one message path against the rig's topics and message definitions; returns its topic."""
    topic, segments = parse(path)
    assert topic in RIG_TOPIC_TYPES, f'{path}: {topic} is not a topic the rig records ({", ".join(RIG_TOPIC_TYPES)})'
    msgtype = RIG_TOPIC_TYPES[topic]
    lengths = canonical_lengths(topic)
    node = (Nodetype.NAME, msgtype)
    for depth, (field, index) in enumerate(segments):
        assert node[0] == Nodetype.NAME, f'{path}: {field!r} follows a value of type {node[1]}, not a message'
        fields = dict(STORE.fielddefs[node[1]][1])
        assert field in fields, f'{path}: {node[1]} has no field {field!r} (fields: {", ".join(fields)})'
        node = fields[field]
        if node[0] in (Nodetype.SEQUENCE, Nodetype.ARRAY):
            assert index is not None, f'{path}: {field} is an array: the path must pick one element'
            length = node[1][1] if node[0] == Nodetype.ARRAY else None
            if depth == 0 and lengths is not None:
                length = lengths.get(field, 0)
            assert length is not None, f'{path}: {topic}.{field} has no canonical length to check the index against'
            assert -length <= index < length, (f'{path}: index {index} outside {topic}.{field}, which carries '
                                               f'{length} values in the rig\'s layout')
            node = node[1][0]
        else:
            assert index is None, f'{path}: {field} is not an array'
    if plotted:
        assert node[0] == Nodetype.BASE and node[1][0] in NUMERIC, f'{path}: a plotted path must end at a number'
    return topic


def layout_topics(layout: dict) -> set[str]:
    return {check_path(path, plotted) for _, path, plotted in message_paths(layout)}


def leaves(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    assert node['direction'] in ('row', 'column') and 0 < node['splitPercentage'] < 100, node
    return leaves(node['first']) + leaves(node['second'])


def plot_series(layout: dict) -> dict[str, list[str]]:
    """{panel id: its series' message paths} of the Plot panels."""
    return {pid: [s['value'] for s in config['paths']] for pid, config in layout['configById'].items()
            if panel_type(pid) == 'Plot'}


def test_layout_has_the_layout_file_structure_and_every_panel_in_its_tree():
    layout = load_layout()
    assert {'configById', 'globalVariables', 'userNodes', 'playbackConfig', 'layout'} <= set(layout)
    panels = leaves(layout['layout'])
    assert len(panels) == len(set(panels)) and set(panels) == set(layout['configById'])
    assert all(re.fullmatch(r'[A-Za-z]+![\w-]+', panel_id) for panel_id in panels)


def test_every_message_path_is_a_recorded_field_within_the_topics_layout():
    layout = load_layout()
    assert len(message_paths(layout)) >= 10
    layout_topics(layout)


def test_the_promised_plots_read_the_indices_topics_py_gives():
    series = [path for paths in plot_series(load_layout()).values() for path in paths]
    signal = topics.SIGNAL_NAMES.index
    dwell = topics.TRANSMISSIBILITY_FIELDS.index
    promised = {
        'road displacement': f'{topics.ROAD_PROFILE}.position[{topics.ROAD_JOINTS.index("road")}]',
        'body displacement': f'{topics.PLANT_STATE}.position[{topics.STATE_JOINTS.index("body")}]',
        'wheel displacement': f'{topics.PLANT_STATE}.position[{topics.STATE_JOINTS.index("wheel")}]',
        'body acceleration': f'{topics.PLANT_SIGNALS}.position[{signal("body_acceleration")}]',
        'suspension stroke': f'{topics.PLANT_SIGNALS}.position[{signal("suspension_stroke")}]',
        'damper force applied': f'{topics.PLANT_SIGNALS}.position[{signal("damper_force")}]',
        'damper force commanded':
            f'{topics.DAMPER_COMMAND}.effort[{topics.COMMAND_JOINTS.index("suspension_damper")}]',
        'measured transmissibility': f'{topics.ANALYSIS_TRANSMISSIBILITY}.position[{dwell("harmonic_ratio")}]',
        'predicted transmissibility': f'{topics.ANALYSIS_TRANSMISSIBILITY}.position[{dwell("averaging_ratio")}]',
    }
    missing = {what: path for what, path in promised.items() if path not in series}
    assert not missing, f'plots missing from the layout: {missing}'
    layout = load_layout()
    ratio_plots = [layout['configById'][pid] for pid, paths in plot_series(layout).items()
                   if promised['measured transmissibility'] in paths]
    assert [p['xAxisVal'] for p in ratio_plots] == ['custom']      # against frequency
    assert ratio_plots[0]['xAxisPath']['value'] == f'{topics.ANALYSIS_TRANSMISSIBILITY}.position[{dwell("freq_hz")}]'
    diagnostics = [c for pid, c in layout['configById'].items() if panel_type(pid) == 'DiagnosticSummary']
    assert [c['topicToRender'] for c in diagnostics] == [topics.DIAGNOSTICS]


def canonical_name(path: str) -> str | None:
    """The joint or field name a JointState path's index stands for on a rig topic (None: not indexed)."""
    topic, segments = parse(path)
    names = {**{t: layout[0] for t, layout in topics.JOINT_STATE_LAYOUTS.items()},
             topics.ANALYSIS_TRANSMISSIBILITY: topics.TRANSMISSIBILITY_FIELDS,
             topics.ANALYSIS_RIDE: topics.RIDE_FIELDS}.get(topic)
    if names is None or len(segments) != 1 or segments[0][1] is None:
        return None
    return names[segments[0][1]]


def test_every_plot_label_names_what_its_index_stands_for():
    """A swapped index (body for wheel) keeps every path valid; its label then gives it away."""
    for panel_id, config in load_layout()['configById'].items():
        for series in config.get('paths', []) if panel_type(panel_id) == 'Plot' else []:
            name = canonical_name(series['value'])
            assert name is None or re.search(rf'\b{name}\b', series['label']), (panel_id, series)


@pytest.mark.parametrize('path', [
    f'{topics.PLANT_STATE}.position[2]',             # /plant/state carries 2 positions
    f'{topics.PLANT_STATE}.effort[0]',               # and no effort
    f'{topics.PLANT_SIGNALS}.position[{len(topics.SIGNAL_NAMES)}]',
    f'{topics.ANALYSIS_TRANSMISSIBILITY}.position[{len(topics.TRANSMISSIBILITY_FIELDS)}]',
    f'{topics.PLANT_STATE}.positon[0]',              # no such field
    f'{topics.PLANT_STATE}.header.stamp',            # a message, not a number
    f'{topics.PLANT_STATE}.position',                # a whole array
    '/plant/states.position[0]',                     # not a rig topic
    f'{topics.DIAGNOSTICS}.status[0].level',         # no canonical length to check against
    f'{topics.PLANT_STATE}.position[:]',             # syntax the check does not read
])
def test_a_wrong_path_is_refused(path):
    with pytest.raises(AssertionError):
        check_path(path, plotted=True)


def test_the_checks_accept_the_paths_they_should():
    for path in (f'{topics.PLANT_STATE}.header.stamp.sec', f'{topics.PLANT_STATE}.position[-1]',
                 f'{topics.ANALYSIS_RIDE}.position[0]', f'{topics.CLOCK}.clock.nanosec'):
        check_path(path, plotted=True)
    check_path(topics.DIAGNOSTICS, plotted=False)


def test_the_package_installs_the_layout():
    """setup.py's data_files put config/foxglove_layout.json into share/skyhook_bringup/config."""
    tree = ast.parse((PACKAGE / 'setup.py').read_text(encoding='utf-8'))
    patterns = [arg.value for node in ast.walk(tree) if isinstance(node, ast.Tuple) and len(node.elts) == 2
                and ast.unparse(node.elts[0]).endswith("'/config'")
                for call in ast.walk(node.elts[1]) if isinstance(call, ast.Call) and ast.unparse(call.func) == 'glob'
                for arg in call.args if isinstance(arg, ast.Constant)]
    assert any(fnmatch(str(LAYOUT.relative_to(PACKAGE)), pattern) for pattern in patterns), patterns


def value_at(message, segments):
    for field, index in segments:
        message = getattr(message, field)
        if index is not None:
            message = message[index]
    return message


@pytest.mark.skipif(not SAMPLE.is_dir(), reason='bags/paper_sample not present')
def test_the_sample_bag_holds_what_the_layout_reads():
    layout = load_layout()
    used = layout_topics(layout)
    with BagReader(SAMPLE) as reader:
        missing = used - set(reader.topics)
        assert missing <= ANALYSIS_TOPICS, f'layout topics not in the sample bag: {sorted(missing)}'
        for topic in used & set(reader.topics):
            assert reader.topics[topic].msgtype == RIG_TOPIC_TYPES[topic], topic
        first = {}
        for _, path, plotted in message_paths(layout):
            topic, segments = parse(path)
            if topic not in reader.topics:
                continue
            if topic not in first:
                first[topic] = reader.decode(next(iter(reader.messages([topic]))))
            value = value_at(first[topic], segments)
            assert not plotted or math.isfinite(float(value)), path
    assert used - missing and len(first) >= 5
