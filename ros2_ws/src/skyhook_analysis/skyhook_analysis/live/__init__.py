"""Live estimators of the analysis node: dwell detection, transmissibility, ISO 2631 ride metrics.

Plain numpy/scipy over sample blocks, no rclpy: the node feeds them, the tests drive them
with synthetic signals.
"""

from .analyzer import AnalysisSettings, DelayMeter, DwellResult, LiveAnalyzer, RideMetrics, RideSummary
from .applied_delay import AppliedDelayMeter
from .iso2631 import WkFilter, wk_response
from .transmissibility import DwellMeasurement, first_harmonic, measure_dwell

__all__ = ['AnalysisSettings', 'AppliedDelayMeter', 'DelayMeter', 'DwellMeasurement', 'DwellResult', 'LiveAnalyzer',
           'RideMetrics', 'RideSummary', 'WkFilter', 'first_harmonic', 'measure_dwell', 'wk_response']
