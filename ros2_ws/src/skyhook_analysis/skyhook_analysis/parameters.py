"""The analysis node's parameters (declared, checked and documented from here)."""

from __future__ import annotations

from skyhook_common.parameters import Parameter, ParameterSpec, dataclass_parameters
from skyhook_common.topics import ANALYSIS_RIDE, DWELL_VERDICT, PLANT_STATE, RIG_CONFIGURATION

from .live.analyzer import AnalysisSettings

CONFIGURATION_SOURCES = ('auto', 'nodes', 'topic')
POSITIVE = {'minimum': 0.0, 'exclusive_minimum': True}
NON_NEGATIVE = {'minimum': 0.0}

SETTINGS = {
    'freq_tolerance': Parameter('', 0.0, 'largest relative period change within a dwell', **POSITIVE),
    'amplitude_tolerance': Parameter('', 0.0, 'largest relative road amplitude change within a dwell', **POSITIVE),
    'harmonic_tolerance': Parameter('', 0.0, "largest rms residual of a road cycle's sine fit, relative to its "
                                    'amplitude', **POSITIVE),
    'min_cycles': Parameter('', 0, 'whole road cycles a stationary segment needs to be measured', minimum=2),
    'settle_tolerance': Parameter('', 0.0, 'cycle-to-cycle relative change of the body amplitude that counts as '
                                  'steady', **POSITIVE),
    'settle_cycles': Parameter('', 0, 'consecutive cycles below settle_tolerance for steady state', minimum=1),
    'window_s': Parameter('', 0.0, 'measured window at the end of each dwell (whole cycles)', 's', **POSITIVE),
    'spectrum_window_s': Parameter('', 0.0, "window at the end of each dwell whose spectrum classifies the response "
                                   '(periodic, subharmonic, quasi-periodic, growing, settling)', 's', **POSITIVE),
    'not_settling_after_s': Parameter('', 0.0, f'{DWELL_VERDICT}: a dwell still not steady this long after its start '
                                      'counts as measured (not settling); a road with end_when_measured ends it '
                                      'then', 's', **POSITIVE),
}

ANALYSIS = ParameterSpec('analysis', [
    *dataclass_parameters(AnalysisSettings, SETTINGS),
    Parameter('plant_node', 'plant', "node whose parameters describe the plant (a relative name: in the analysis' "
              'namespace, /rig1/plant for an analysis in /rig1; an absolute one as given)'),
    Parameter('controller_node', 'controller', 'node whose parameters describe the controller'),
    Parameter('road_node', 'road', 'node whose parameters describe the road (optional)'),
    Parameter('configuration_source', 'auto', "where the rig's parameters come from: auto (the nodes, else "
              f'{RIG_CONFIGURATION} from a replayed bag), nodes or topic', choices=CONFIGURATION_SOURCES),
    Parameter('parameter_timeout_s', 30.0, "wait this long (wall) for the nodes' parameters", 's', **POSITIVE),
    Parameter('link', '', "the controller's network link as JSON (the launcher's --controller-netns, docs/hil.md; "
              '"" = loopback), kept in the rig configuration'),
    Parameter('report_dir', '', 'write report.md, CSV and PNG here when the run ends ("" = no report)'),
    Parameter('offline_reference', True, 'report: also run the offline references (replica, DDE, control-rate '
              'study) at the measured dwells'),
    Parameter('control_rate_divisors', [2, 4, 10], 'report: the control-rate study re-runs the loop offline at h / d '
              'for each d (whole numbers >= 2; [1] = no study)', minimum=1),
    Parameter('ride_period_s', 1.0, f'sim time between {ANALYSIS_RIDE} messages', 's', **POSITIVE),
    Parameter('plant_gone_timeout_s', 2.0, f'finish (report, exit 0) once {PLANT_STATE} has had no publisher this '
              'long after data (0 = never)', 's', **NON_NEGATIVE),
    Parameter('plant_silent_timeout_s', 10.0, 'finish after data when no state came for this long (0 = never)', 's',
              **NON_NEGATIVE),
])
