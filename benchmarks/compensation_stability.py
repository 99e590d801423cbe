"""Delay compensation: the averaged stability limit along tau, with and without it.

For each variant of compensation_grid.py that the averaging models (the on-off skyhook
with the command delay model `force` without compensation, with the state predictor,
road `zero` and `held`, and with the phase lead g = 0.1; the paper and `coefficient`
models without and with the lead) and each
frequency of its two bands (body mode, wheel hop; road amplitude 1 cm): the averaged
steady state (numerics.averaging, which models the compensators in continuous time) is
continued along TAUS_S from tau -> 0 up to the first delay at which it is unstable
(an eigenvalue of the slow flow with a positive real part) or lost (no converged steady
state), then bisected BISECTIONS times between the last stable delay and that one. A
band's limit is its smallest over the frequencies. The from-rest limits of the replica
(compensation_grid.py --limits) are the other half of the comparison.

Before that, the averaged peaks of the grid (the largest averaged body transmissibility
over each band's frequencies at tau = 5, 10, 20, 50 ms), beside the replica's peaks of
compensation_grid.py.

Run: source scripts/env.sh && python benchmarks/compensation_stability.py [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
from compensation_grid import BODY_FREQS_HZ, VARIANTS, WHEEL_FREQS_HZ
from compensation_grid import TAUS_S as GRID_TAUS_S

from skyhook_analysis.numerics.averaging import sweep_tau
from skyhook_analysis.numerics.models import DamperLaw
from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.compensation import CompensationConfig

TAUS_S = tuple(np.round(np.concatenate([np.arange(0.0025, 0.1, 0.0025), np.arange(0.1, 0.3, 0.01),
                                        np.arange(0.3, 1.0001, 0.05)]), 6))
BISECTIONS = 5
AMPLITUDE_M = 0.01
BANDS = {'body': BODY_FREQS_HZ, 'wheel hop': WHEEL_FREQS_HZ}


def averaged_variants() -> list[tuple[str, str, CompensationConfig | None]]:
    """(label, model, compensation) of the grid's variants the averaging models (not the
    predictor with the coefficient model)."""
    out = []
    for label, model, values in VARIANTS:
        compensation = CompensationConfig.from_parameters(values) if values else None
        try:
            DamperLaw(model, 0.01, compensation=compensation)
        except ParameterError:
            continue
        out.append((label, model, compensation))
    return out


def _failure(result) -> np.ndarray:
    return ~(result.stable & result.converged)


def first_loss(params, model: str, compensation, freq_hz: float) -> tuple[float | None, str]:
    """(first delay at which the averaged steady state is unstable or lost, 'unstable'/'lost'), or (None, '')."""
    taus = np.asarray(TAUS_S)
    result = sweep_tau(params, model, freq_hz, taus, AMPLITUDE_M, compensation=compensation)
    bad = np.flatnonzero(_failure(result))
    if not bad.size:
        return None, ''
    index = int(bad[0])
    if index == 0:
        return float(taus[0]), 'unstable' if result.converged[0] else 'lost'
    low, high = float(taus[index - 1]), float(taus[index])
    kind = 'unstable' if result.converged[index] else 'lost'
    for _ in range(BISECTIONS):
        middle = 0.5 * (low + high)
        probe = sweep_tau(params, model, freq_hz, [low, middle], AMPLITUDE_M, compensation=compensation)
        if _failure(probe)[-1]:
            high, kind = middle, 'unstable' if probe.converged[-1] else 'lost'
        else:
            low = middle
    return high, kind


def limits() -> list[dict]:
    params = QuarterCarParams()
    rows = []
    for label, model, compensation in averaged_variants():
        row = {'model': model, 'compensation': label}
        for band, freqs in BANDS.items():
            losses = [(first_loss(params, model, compensation, f), f) for f in freqs]
            found = [(tau, kind, f) for (tau, kind), f in losses if tau is not None]
            row[band] = min(found) if found else None
        rows.append(row)
    return rows


def averaged_peaks() -> list[dict]:
    """Averaged body and wheel-hop band peaks |X2 / X_in| of every variant at the grid's delays."""
    from skyhook_analysis.numerics.averaging import predict_transmissibility
    params = QuarterCarParams()
    rows = []
    for label, model, compensation in averaged_variants():
        for tau in GRID_TAUS_S:
            row = {'model': model, 'compensation': label, 'tau_s': tau}
            for band, freqs in BANDS.items():
                result = predict_transmissibility(params, model, tau, list(freqs), AMPLITUDE_M,
                                                  compensation=compensation)
                i = int(np.argmax(result.transmissibility))
                row[band] = (float(result.transmissibility[i]), freqs[i],
                             bool(result.stable[i] and result.converged[i]))
            rows.append(row)
    return rows


def _peak(cell) -> str:
    value, freq, stable = cell
    return f"{value:.3f} ({freq:g}){'' if stable else ' unstable'}"


def _cell(found) -> str:
    if found is None:
        return f'none up to {TAUS_S[-1] * 1e3:g} ms'
    tau, kind, freq = found
    return f'{tau * 1e3:.1f} ms, {kind} ({freq:g} Hz)'


def peaks_markdown(rows: list[dict]) -> str:
    lines = ['| model | compensation | tau (ms) | body peak, averaged (Hz) | wheel-hop band, averaged (Hz) |',
             '|---|---|---|---|---|']
    lines += [f"| {r['model']} | {r['compensation']} | {r['tau_s'] * 1e3:g} | {_peak(r['body'])} | "
              f"{_peak(r['wheel hop'])} |" for r in rows]
    return '\n'.join(lines)


def markdown(rows: list[dict]) -> str:
    lines = ['| model | compensation | body band: averaged limit | wheel-hop band: averaged limit |',
             '|---|---|---|---|']
    lines += [f"| {r['model']} | {r['compensation']} | {_cell(r['body'])} | {_cell(r['wheel hop'])} |" for r in rows]
    return '\n'.join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--json', help='also write the rows to this JSON file')
    args = parser.parse_args()
    start = time.perf_counter()
    peaks = averaged_peaks()
    print(f'# averaged peaks ({time.strftime("%Y-%m-%d")}, {platform.processor() or platform.machine()})\n')
    print(peaks_markdown(peaks), flush=True)
    rows = limits()
    elapsed = time.perf_counter() - start
    print(f'\n# averaged stability limits along tau ({elapsed:.0f} s in all)\n')
    print(markdown(rows))
    if args.json:
        with open(args.json, 'w') as handle:
            json.dump({'peaks': peaks, 'limits': rows, 'elapsed_s': elapsed}, handle, indent=1)


if __name__ == '__main__':
    main()
