"""Evaluate one chunk of a campaign: pure functions of the chunk, calling the rig's numerics.

`evaluate_chunk` is what a Dask worker (or this process) runs. It shares nothing
between chunks: every result is a function of the chunk's points, the computations and
their settings only. The continuous-time numerics run the chunk's frequencies as one
batch (each frequency's DDE and Floquet result does not depend on the batch; averaging
is continued along the chunk's frequencies); the replica runs point by point. A chunk
whose batch raises is evaluated again point by point, and a point that raises gets its
error in the `error` column instead of outputs. BLAS runs on one thread (a multi-threaded
LAPACK solve rounds differently), so a point's floats are the same in any process.
"""

from __future__ import annotations

import math
import traceback

import numpy as np
from threadpoolctl import threadpool_limits

from skyhook_analysis.live.analyzer import ride_summary
from skyhook_analysis.live.iso2631 import F2_HZ, WkFilter
from skyhook_analysis.numerics.averaging import solve_steady_state
from skyhook_analysis.numerics.dde import DdeOptions, simulate_dde_batch
from skyhook_analysis.numerics.models import DamperLaw
from skyhook_analysis.numerics.replica import setup_from_parameters
from skyhook_analysis.numerics.stability import StabilityOptions, StabilityVerdicts, stability_row
from skyhook_common.delay_models import model_settings
from skyhook_common.vehicle import QuarterCarParams
from skyhook_plant.quarter_car import derived_signals
from skyhook_plant.road import HarmonicRoad, Iso8608Road


def _dde_options(settings, protocol):
    return DdeOptions(max_step_s=settings['dde_max_step_s'], min_steps_per_period=settings['dde_min_steps_per_period'],
                      protocol=protocol, duration_s=settings['paper_duration_s'],
                      measure_s=settings['paper_measure_s'], max_duration_s=settings['steady_max_duration_s'])


def _averaging(params, law, freqs, b, settings):
    avg = solve_steady_state(params, law, freqs, b)
    return {'averaging_transmissibility': avg.transmissibility, 'averaging_max_real_eig_per_s': avg.max_real_eigenvalue,
            'averaging_stable': avg.stable, 'averaging_converged': avg.converged}


def _dde(protocol):
    def run(params, law, freqs, b, settings):
        res = simulate_dde_batch(params, law, freqs, b, _dde_options(settings, protocol))
        cols = {f'dde_{protocol}_transmissibility_max': res.transmissibility_max,
                f'dde_{protocol}_transmissibility_h1': res.transmissibility_h1,
                f'dde_{protocol}_periodic': res.periodic, f'dde_{protocol}_sliding_fraction': res.sliding_fraction}
        if protocol == 'steady':
            cols['dde_steady_simulated_s'] = res.simulated_s
        return cols
    return run


def _stability(params, law, freqs, b, settings):
    options = StabilityOptions(dde=_dde_options(settings, 'paper'),
                               from_rest_duration_s=settings['from_rest_duration_s'],
                               half_step=settings['half_step'])
    row, _ = stability_row(params, law, freqs, b, options)
    verdicts = StabilityVerdicts(model=law.model, tau_s=np.full(freqs.size, law.tau_s), freq_hz=freqs,
                                 road_amplitude_m=b, **row)
    return {**row, 'floquet_stable': verdicts.floquet_stable, 'consistent': verdicts.consistent,
            'averaging_wrong': verdicts.averaging_wrong}


#: continuous-time computations: (params, law, freqs, b, settings) -> columns over freqs
BATCHED = {'averaging': _averaging, 'dde_steady': _dde('steady'), 'dde_paper': _dde('paper'),
           'stability': _stability}


class _SampledRoad:
    """A road profile whose samples on one time grid are computed once, for the replica and the metrics.

    The replica samples the road on the stamps k h (as the road node does); the ride
    metrics need the same samples: a random road's sum of cosines is the costly part.
    """

    def __init__(self, profile, t_s: np.ndarray):
        self.profile = profile
        self.duration_s = profile.duration_s
        self._t_s = t_s
        self._samples = profile.sample(t_s)

    def sample(self, t_s):
        t = np.asarray(t_s, dtype=float)
        if t.shape == self._t_s.shape and np.array_equal(t, self._t_s):
            return self._samples
        return self.profile.sample(t_s)


def _replica(params: QuarterCarParams, point: dict, settings: dict) -> dict:
    """One discretized-rig run (the live rig's code) and its ride metrics over the last window."""
    applies_to, damper_mode = model_settings(point['delay_model'])
    parameters = {**{k: getattr(params, k) for k in QuarterCarParams.field_names()},
                  'period_s': point['period_s'], 'substeps': settings['replica_substeps'],
                  'damper_mode': damper_mode, 'law': point['law'], 'tau_s': point['tau_s'],
                  'delay_jitter_s': point['delay_jitter_s'], 'delay_seed': point['delay_seed']}
    if applies_to is not None:
        parameters['delay_applies_to'] = applies_to
    setup = setup_from_parameters(parameters)
    duration_s = settings['replica_duration_s']
    if point['road'] == 'harmonic':
        profile = HarmonicRoad(amplitude_m=point['road_amplitude_m'], freq_hz=point['freq_hz'])
    else:
        profile = Iso8608Road(road_class=point['road_class'], speed_mps=point['speed_mps'],
                              duration_s=duration_s + 2 * point['period_s'], seed=point['road_seed'])
    period_ns = setup.plant.period_ns
    steps = round(duration_s * 1e9 / period_ns)
    road = _SampledRoad(profile, (np.arange(steps + 1, dtype=np.int64) * period_ns) * 1e-9)
    result = setup.simulate(road, duration_s)
    t_s = result.t_s[:-1]
    window = t_s >= t_s[-1] + point['period_s'] - settings['replica_measure_s'] - 1e-12
    x_in, v_in = (a[:-1] for a in road.sample(result.t_s))
    signals = derived_signals(params, result.states[:-1].T, x_in, v_in, result.damper_force_n)
    rate_hz = 1.0 / point['period_s']
    accel = np.asarray(signals.body_acceleration_mps2)
    weighted = WkFilter(rate_hz).apply(accel) if rate_hz >= 4.0 * F2_HZ else np.full_like(accel, math.nan)
    rows = np.column_stack([t_s, weighted, accel, signals.suspension_stroke_m, signals.tyre_dynamic_force_n])[window]
    ride = ride_summary(rows, params.static_tyre_load_n, point['period_s'])
    transmissibility = math.nan
    if point['road'] == 'harmonic':
        transmissibility = result.body_transmissibility(point['freq_hz'], point['road_amplitude_m'], duration_s,
                                                        settings['replica_measure_s']).first_harmonic
    return {'replica_weighted_body_accel_rms_mps2': ride.weighted_body_accel_rms_mps2,
            'replica_body_accel_rms_mps2': ride.body_accel_rms_mps2, 'replica_stroke_rms_m': ride.stroke_rms_m,
            'replica_dynamic_tyre_load_rms_ratio': ride.dynamic_tyre_load_rms_ratio,
            'replica_body_transmissibility_h1': transmissibility, 'replica_tau_effective_s': result.tau_effective_s}


def _batched_columns(job, points):
    """Every batched computation over the points' frequencies (one line: the rest is shared)."""
    params = QuarterCarParams(**job['vehicle'])
    first = points[0]
    law = DamperLaw(first['delay_model'], first['tau_s'])
    freqs = np.array([p['freq_hz'] for p in points], dtype=float)
    cols = {}
    for name in job['compute']:
        if name in BATCHED:
            cols.update(BATCHED[name](params, law, freqs, first['road_amplitude_m'], job['settings']))
    return cols


def _error_text(err: BaseException) -> str:
    last = traceback.extract_tb(err.__traceback__)[-1:] if err.__traceback__ else []
    where = f' ({last[0].filename.rsplit("/", 1)[-1]}:{last[0].lineno})' if last else ''
    return f'{type(err).__name__}: {err}{where}'


def _row(point, values, error=None):
    row = {k: v for k, v in point.items()}
    for name, value in values.items():
        row[name] = value.item() if isinstance(value, np.generic) else value
    row['error'] = error
    return row


def evaluate_chunk(job: dict, chunk: dict, numba_threads: int | None = None) -> list[dict]:
    """The table rows of one chunk: each point's parameters, outputs and error (None if none).

    Args:
        job: {'compute': names, 'settings': checked settings, 'vehicle': vehicle fields}.
        chunk: {'chunk_id', 'points': [point dicts with point_index, point_id, axis values]}.
        numba_threads: threads of the compiled numerics in this process (None: as they are).
    """
    if numba_threads is not None:
        import numba
        numba.set_num_threads(max(1, min(int(numba_threads), numba.config.NUMBA_NUM_THREADS)))
    with threadpool_limits(limits=1):
        return _evaluate(job, chunk['points'])


def _evaluate(job, points):
    batched = [c for c in job['compute'] if c in BATCHED]
    per_point = [[dict() for _ in points], [None] * len(points)]
    if batched:
        try:
            cols = _batched_columns(job, points)
            for i in range(len(points)):
                per_point[0][i].update({k: v[i] for k, v in cols.items()})
        except Exception:
            for i, point in enumerate(points):
                try:
                    cols = _batched_columns(job, [point])
                    per_point[0][i].update({k: v[0] for k, v in cols.items()})
                except Exception as err:
                    per_point[1][i] = _error_text(err)
    if 'replica' in job['compute']:
        params = QuarterCarParams(**job['vehicle'])
        for i, point in enumerate(points):
            if per_point[1][i] is not None:
                continue
            try:
                per_point[0][i].update(_replica(params, point, job['settings']))
            except Exception as err:
                per_point[1][i] = _error_text(err)
    return [_row(p, values, error) for p, values, error in zip(points, *per_point)]
