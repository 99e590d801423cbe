"""The rig's topic contract: names, joint names and QoS depth (no rclpy import).

Every rig topic carries standard messages in SI units, stamped in sim time (the plant's
/clock). docs/design.md has the full topic table.

The names below are those of a rig in the root namespace (what today's bags hold). The
nodes create every rig topic but /clock by its relative name (relative()), so a node
namespace moves a whole rig: `__ns:=/rig1` puts /plant/state on /rig1/plant/state.
/clock stays absolute (the ROS convention); a second rig in one domain remaps it inside
its namespace (`-r /clock:=/rig1/clock`, as the launchers do for --namespace).
"""

CLOCK = '/clock'
ROAD_PROFILE = '/road/profile'          # sensor_msgs/JointState: name [road], position [x_in], velocity [x_in']
# sensor_msgs/JointState: name [wheel, body], position [x1, x2], velocity [x1', x2']
PLANT_STATE = '/plant/state'
PLANT_SIGNALS = '/plant/signals'        # sensor_msgs/JointState: name SIGNAL_NAMES, position = the values (SI)
DAMPER_COMMAND = '/damper/command'      # sensor_msgs/JointState: name [suspension_damper], effort [F], velocity [vr]
# diagnostic_msgs/DiagnosticArray; relative like the other rig topics (the analysis reads the controller's, and
# must not read another rig's): /diagnostics in the root namespace, where an aggregator expects it
DIAGNOSTICS = '/diagnostics'
# sensor_msgs/JointState: name TRANSMISSIBILITY_FIELDS, position = values
ANALYSIS_TRANSMISSIBILITY = '/analysis/transmissibility'
ANALYSIS_RIDE = '/analysis/ride'        # sensor_msgs/JointState: name RIDE_FIELDS, position = values
RIG_CONFIGURATION = '/analysis/rig_configuration'  # std_msgs/String: JSON of the nodes' parameters (transient local)
# sensor_msgs/TimeReference from each observer: header.stamp = the newest /plant/state it has handled, source = its
# node name; the lockstep plant's back-pressure (observer_progress.py)
OBSERVER_PROGRESS = '/rig/observer_progress'
# sensor_msgs/TimeReference from the analysis: its verdict on the dwell in progress. header.stamp = the sim time up to
# which every road cycle has been judged; time_ref = the end of the road cycle at which the dwell counted as measured
# (0 while it is not); source = why ('measuring', 'steady', 'not settling'). A stepped sine with end_when_measured
# ends its dwells by it (road.SteppedSineRoad.end_dwell).
DWELL_VERDICT = '/analysis/dwell_verdict'
#: the topics that move with a rig's namespace (every rig topic but /clock)
RIG_TOPICS = (ROAD_PROFILE, PLANT_STATE, PLANT_SIGNALS, DAMPER_COMMAND, DIAGNOSTICS, ANALYSIS_TRANSMISSIBILITY,
              ANALYSIS_RIDE, RIG_CONFIGURATION, OBSERVER_PROGRESS, DWELL_VERDICT)

ROAD_JOINTS = ('road',)
STATE_JOINTS = ('wheel', 'body')
COMMAND_JOINTS = ('suspension_damper',)
SIGNAL_NAMES = ('body_acceleration', 'wheel_acceleration', 'suspension_stroke', 'suspension_velocity',
                'tyre_deflection', 'tyre_dynamic_force', 'damper_force')
# Canonical JointState layout of each per-step topic: joint names, filled fields, values per field.
JOINT_STATE_LAYOUTS = {
    ROAD_PROFILE: (ROAD_JOINTS, ('position', 'velocity'), (1, 1)),
    PLANT_STATE: (STATE_JOINTS, ('position', 'velocity'), (2, 2)),
    PLANT_SIGNALS: (SIGNAL_NAMES, ('position',), (len(SIGNAL_NAMES),)),
    DAMPER_COMMAND: (COMMAND_JOINTS, ('effort', 'velocity'), (1, 1)),
}
# One /analysis/transmissibility message per measured dwell (ratios are |x2| / b; 1/0 for yes/no).
TRANSMISSIBILITY_FIELDS = (
    'freq_hz', 'road_amplitude_m', 'peak_ratio', 'harmonic_ratio', 'harmonic_phase_rad', 'steady', 'steady_after_s',
    'cycle_variation', 'window_s', 'cycles', 'averaging_ratio', 'averaging_stable', 'averaging_max_real_per_s',
    'peak_vs_averaging',
    'harmonic_vs_averaging', 'passive_exact_ratio', 'harmonic_vs_passive', 'weighted_body_accel_rms_mps2',
    'stroke_rms_m', 'dynamic_tyre_load_rms_ratio')
RIDE_FIELDS = ('duration_s', 'weighted_body_accel_rms_mps2', 'body_accel_rms_mps2', 'stroke_rms_m',
               'dynamic_tyre_load_rms_ratio')

# Reliable, keep-last history: a subscriber may fall this many messages behind a
# publisher without losing one (about 20 s of the lockstep rig's full rate). Fast DDS
# allocates the history as it fills, so an idle deep history costs no memory; a reliable
# keep-all writer is no alternative here: its publish fails once a reader lags.
RIG_QOS_DEPTH = 100_000


def relative(name: str) -> str:
    """The name a node creates a rig topic by: relative to its namespace ('/plant/state' ->
    'plant/state'); /clock, and any name that is not a rig topic, as given."""
    return name.lstrip('/') if name in RIG_TOPICS else name


def normalize_namespace(namespace: str) -> str:
    """'' for the root namespace, else '/name' without a trailing slash ('rig1/' -> '/rig1')."""
    namespace = namespace.strip().strip('/')
    return f'/{namespace}' if namespace else ''


def in_namespace(name: str, namespace: str) -> str:
    """The resolved name of rig topic `name` in a rig in `namespace` (/clock remapped inside it,
    as the launchers do): in_namespace('/plant/state', '/rig1') == '/rig1/plant/state'."""
    namespace = normalize_namespace(namespace)
    return namespace + name if name in RIG_TOPICS or name == CLOCK else name


def rig_namespaces(names) -> list[str]:
    """The namespaces of the rigs whose topics are among `names` (e.g. a bag's topics): the
    prefix of each name ending in /plant/state, /damper/command or /road/profile ('' for the root), sorted."""
    found = set()
    for name in names:
        for topic in (PLANT_STATE, DAMPER_COMMAND, ROAD_PROFILE):
            if name.endswith(topic):
                found.add(name[:-len(topic)])
    return sorted(found)
