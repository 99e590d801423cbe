"""Figures of the paper reproduction, drawn from result objects (no computing here).

Every function takes results (AveragingResult, DdeResult, FloquetResult or plain arrays),
draws one figure with matplotlib (Agg, no display needed) and returns it; `save` writes a
PNG. Each figure's title names the delay model, tau and the vehicle parameters.
"""

from __future__ import annotations

import matplotlib

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def params_text(params) -> str:
    """One line with the vehicle parameters, for figure captions."""
    return (f'm1={params.m1:g} kg, m2={params.m2:g} kg, k1={params.k1:g} N/m, k2={params.k2:g} N/m, '
            f'zeta1={params.zeta1:g}, zeta_min={params.zeta_min:g}, zeta_max={params.zeta_max:g}')


def _finish(fig, ax, title, params, xlabel='excitation frequency (Hz)', ylabel='body transmissibility |x2|/b'):
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(True, which='both', alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle(title, fontsize=10)
    fig.text(0.5, 0.01, params_text(params), ha='center', fontsize=7, color='0.3')
    fig.tight_layout(rect=(0, 0.03, 1, 1))
    return fig


def averaging_vs_numerics(params, averaging, numerics):
    """Fig. 2: averaging (line) against the delayed numerics (paper's max measure, circles)."""
    fig, ax = plt.subplots(figsize=(7, 4.5))
    ax.semilogy(averaging.freqs_hz, averaging.transmissibility, '-', label='averaging')
    ok = numerics.periodic
    ax.semilogy(numerics.freqs_hz[ok], numerics.transmissibility_max[ok], 'o', mfc='none',
                label=f'numerics: max of last {numerics.options.measure_s:g} s (paper)')
    ax.semilogy(numerics.freqs_hz[ok], numerics.transmissibility_h1[ok], '+', label='numerics: first harmonic')
    if np.any(~ok):
        ax.semilogy(numerics.freqs_hz[~ok], numerics.transmissibility_max_raw[~ok], 'x', color='red',
                    label='numerics: not periodic (max of window)')
    return _finish(fig, ax, f'Averaging vs numerics: {averaging.law.label()}', params)


def skyhook_vs_passive(params, skyhook_curves, passive_curves, method: str):
    """Fig. 3/4: skyhook against passive dampers.

    Curves are (label, freqs, values, periodic) or (label, freqs, values, periodic, raw):
    with raw, the points that were not periodic are drawn from raw as crosses.
    """
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for label, f, v, ok, *raw in skyhook_curves:
        ax.semilogy(f[ok], v[ok], '-', label=label)
        if raw and np.any(~ok):
            ax.semilogy(f[~ok], raw[0][~ok], 'x', label=f'{label}: not periodic')
    for label, f, v, ok, *raw in passive_curves:
        line, = ax.semilogy(f[ok], v[ok], 'o--', mfc='none', ms=3, label=label)
        if raw and np.any(~ok):
            ax.semilogy(f[~ok], raw[0][~ok], 'x', color=line.get_color(),
                        label=f'{label}: not settled (max of window)')
    return _finish(fig, ax, f'Skyhook vs passive ({method})', params)


def stability_vs_tau(params, model, taus_s, curves, floquet=None):
    """Fig. 5: largest real part of the slow-flow eigenvalues vs tau, per frequency.

    curves: {freq_hz: AveragingResult over taus_s}; floquet: optional
    {freq_hz: (taus_s, exponent_per_s)} drawn as markers on the same axes (1/s).
    """
    fig, ax = plt.subplots(figsize=(7, 4.5))
    for i, (f, res) in enumerate(curves.items()):
        color = f'C{i}'
        ax.plot(taus_s * 1e3, res.max_real_eigenvalue, '-', color=color, label=f'averaging, {f:g} Hz')
        if floquet and f in floquet:
            t, e = floquet[f]
            ax.plot(np.asarray(t) * 1e3, e, 'o', color=color, mfc='none',
                    label=f'Floquet (no averaging), {f:g} Hz')
    ax.axhline(0.0, color='k', lw=0.8)
    title = f'Stability vs delay, delay model {model}'
    if floquet:
        title += ': averaged prediction vs Floquet exponent ln|mu|/T'
    return _finish(fig, ax, title, params, xlabel='tau (ms)',
                   ylabel='largest real part (1/s)')


def stability_map(params, model, taus_s, freqs_hz, max_real, floquet_points=None):
    """Fig. 6: (tau, frequency) map of the averaged largest real part; zero contour.

    floquet_points: optional (taus_s, freqs_hz, stable) of Floquet results, drawn as
    filled (stable) or crossed (unstable) markers.
    """
    fig, ax = plt.subplots(figsize=(7, 5))
    grid = np.asarray(max_real)
    lim = float(np.nanpercentile(np.abs(grid), 90)) or 1.0
    mesh = ax.pcolormesh(np.asarray(taus_s) * 1e3, freqs_hz, grid, cmap='RdBu_r', vmin=-lim, vmax=lim,
                         shading='auto')
    ax.contour(np.asarray(taus_s) * 1e3, freqs_hz, grid, levels=[0.0], colors='k', linewidths=1.0)
    fig.colorbar(mesh, ax=ax, extend='both', label='averaging: largest real part (1/s); black: 0')
    ax.plot([], [], 'k-', label='averaging: stability boundary')
    if floquet_points is not None:
        t, f, stable = (np.asarray(a) for a in floquet_points)
        known = ~np.isnan(stable.astype(float))
        s = known & (stable == 1)
        u = known & (stable == 0)
        ax.plot(t[s] * 1e3, f[s], 'o', color='k', ms=5, label='Floquet: stable')
        ax.plot(t[u] * 1e3, f[u], 'x', color='m', ms=7, mew=2, label='Floquet: unstable')
        if np.any(~known):
            ax.plot(t[~known] * 1e3, f[~known], 's', mfc='none', color='0.4', label='Floquet: no orbit found')
    return _finish(fig, ax, f'Stability map, delay model {model}', params, xlabel='tau (ms)',
                   ylabel='excitation frequency (Hz)')


def save(fig, path) -> None:
    """Write fig as PNG and close it."""
    fig.savefig(path, dpi=120)
    plt.close(fig)
