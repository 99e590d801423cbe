"""Figures from a campaign's table: heat maps, curves and skyhook-stability's map.

Each plot of the campaign file (spec.PLOT_KINDS) becomes plots/<name>.png in the output
folder. Rows are selected by the plot's `where`; points with an error are left out
(NaN). The stability map is drawn by skyhook-stability's own plot_map.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from skyhook_campaign.spec import Campaign


def _columns(table) -> dict:
    return {name: table.column(name).to_pylist() for name in table.column_names}


def _select(cols: dict, where: dict) -> np.ndarray:
    n = len(cols['point_id'])
    keep = np.ones(n, dtype=bool)
    for name, value in where.items():
        keep &= np.array([v == value for v in cols[name]], dtype=bool)
    return keep


def _values(cols, name, keep) -> np.ndarray:
    raw = [cols[name][i] for i in np.flatnonzero(keep)]
    return np.array([math.nan if v is None else float(v) for v in raw], dtype=float)


def _distinct(cols, name, keep):
    seen = []
    for i in np.flatnonzero(keep):
        if cols[name][i] not in seen:
            seen.append(cols[name][i])
    return seen


def _heatmap(campaign, cols, plot, plots):
    plt = plots.plt
    keep = _select(cols, plot['where'])
    facets = _distinct(cols, plot['facet'], keep) if 'facet' in plot else [None]
    fig, axes = plt.subplots(1, len(facets), figsize=(5.5 * len(facets), 4.5), squeeze=False)
    value = plot['value'][0]
    for ax, facet in zip(axes[0], facets):
        sel = keep & (_select(cols, {plot['facet']: facet}) if facet is not None else True)
        xs, ys = sorted(set(_distinct(cols, plot['x'], sel))), sorted(set(_distinct(cols, plot['y'], sel)))
        grid = np.full((len(ys), len(xs)), math.nan)
        for i in np.flatnonzero(sel):
            v = cols[value][i]
            grid[ys.index(cols[plot['y']][i]), xs.index(cols[plot['x']][i])] = math.nan if v is None else float(v)
        mesh = ax.pcolormesh(xs, ys, np.ma.masked_invalid(grid), shading='auto', cmap='viridis')
        fig.colorbar(mesh, ax=ax, label=value)
        ax.set_facecolor('0.8')
        ax.set_xlabel(plot['x'])
        ax.set_ylabel(plot['y'])
        if facet is not None:
            ax.set_title(f"{plot['facet']} = {facet}")
    return fig


def _curve(campaign, cols, plot, plots):
    plt = plots.plt
    keep = _select(cols, plot['where'])
    fig, ax = plt.subplots(figsize=(8, 5))
    series = _distinct(cols, plot['series'], keep) if 'series' in plot else [None]
    for value in plot['value']:
        for s in series:
            sel = keep & (_select(cols, {plot['series']: s}) if s is not None else True)
            x = _values(cols, plot['x'], sel)
            y = _values(cols, value, sel)
            order = np.argsort(x, kind='stable')
            label = ' '.join(t for t in (value if len(plot['value']) > 1 else '',
                                         f"{plot['series']}={s}" if s is not None else '') if t)
            ax.plot(x[order], y[order], '.-', label=label or value)
    ax.set_xlabel(plot['x'])
    ax.set_ylabel(plot['value'][0] if len(plot['value']) == 1 else 'value')
    if plot['log_y']:
        ax.set_yscale('log')
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def _grid(cols, name, keep, taus, freqs, fill):
    """The column over the (tau, f) grid, fill where no row (or a null) is."""
    grid = [[fill] * len(freqs) for _ in taus]
    for i in np.flatnonzero(keep):
        if cols[name][i] is not None:
            grid[taus.index(cols['tau_s'][i])][freqs.index(cols['freq_hz'][i])] = cols[name][i]
    return grid


#: what a stability-map cell without a verdict shows (an errored point: no orbit)
_FILL = {'floquet_orbit': ('none', object), 'from_rest_outcome': ('bounded', object)}


def _stability_maps(campaign, cols, plot, out_dir):
    """skyhook-stability's figure per delay model (and road amplitude); an errored point has no orbit."""
    from skyhook_analysis.numerics.stability import ROW_COLUMNS, StabilityVerdicts
    from skyhook_analysis.stability_cli import plot_map
    written = []
    for model in campaign.axes['delay_model']:
        for b in campaign.axes['road_amplitude_m']:
            keep = _select(cols, {'delay_model': model, 'road_amplitude_m': b})
            taus = sorted(set(_distinct(cols, 'tau_s', keep)))
            freqs = sorted(set(_distinct(cols, 'freq_hz', keep)))
            arrays = {}
            for name in ROW_COLUMNS:
                fill, dtype = _FILL.get(name, (False, bool) if name.endswith(('_stable', '_converged'))
                                        else (math.nan, float))
                arrays[name] = np.array(_grid(cols, name, keep, taus, freqs, fill), dtype=dtype)
            tt, ff = np.meshgrid(np.array(taus, dtype=float), np.array(freqs, dtype=float), indexing='ij')
            verdicts = StabilityVerdicts(model=model, tau_s=tt, freq_hz=ff, road_amplitude_m=b, **arrays)
            suffix = f'_{model}' + (f'_b{b:g}' if len(campaign.axes['road_amplitude_m']) > 1 else '')
            path = out_dir / f"{plot['name']}{suffix}.png"
            plot_map(campaign.params, verdicts, path)
            written.append(path)
    return written


def draw(campaign: Campaign, table, out) -> list[Path]:
    """Draw every plot of the campaign from its table into out/plots; the files written."""
    from skyhook_analysis.report import plots
    out_dir = Path(out) / 'plots'
    out_dir.mkdir(parents=True, exist_ok=True)
    cols = _columns(table)
    written = []
    for plot in campaign.plots:
        if plot['kind'] == 'stability_map':
            written += _stability_maps(campaign, cols, plot, out_dir)
            continue
        fig = (_heatmap if plot['kind'] == 'heatmap' else _curve)(campaign, cols, plot, plots)
        fig.suptitle(f'{campaign.name}: {plot["name"]}', fontsize=10)
        fig.tight_layout()
        path = out_dir / f"{plot['name']}.png"
        plots.save(fig, path)
        written.append(path)
    return written
