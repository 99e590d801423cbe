"""A campaign file: its keys, their checks, the expansion of its axes into points and chunks.

A campaign is a grid: the product of its axes (law, delay model, tau, control period,
road, ...), the computations run at each point, their settings and the plots drawn from
the table. `load_campaign` checks everything before any work starts: an unknown key or a
bad value is a ParameterError naming the key (`axes.tau_s`, `plots[1].value`).

Points are grouped in chunks, the unit of work: the points of a line (every axis fixed
but freq_hz) in axis order, at most `settings.chunk_points` of them. The chunks depend
only on the campaign, so the table's floats do not depend on how many workers run it.
A point's id is a hash of its canonical parameters.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml

from skyhook_common.delay_models import MODEL_NAMES
from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.laws import law_names
from skyhook_plant.road import ISO8608_CLASS_GD_N0_M3

ROADS = ('harmonic', 'iso8608')


@dataclass(frozen=True)
class Axis:
    """One axis of the grid: its value type, default, checks and which road it belongs to."""

    name: str
    kind: str
    default: object
    doc: str
    choices: tuple = ()
    minimum: float | None = None
    exclusive: bool = False
    road: str | None = None

    def check(self, key: str, value):
        """The value as the table stores it (str, float or int), or ParameterError."""
        if self.kind == 'choice':
            if not isinstance(value, str) or value not in self.choices:
                raise ParameterError(key, value, f"each value must be one of {', '.join(self.choices)}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(key, value, 'each value must be a number')
        if self.kind == 'int':
            if int(value) != value:
                raise ParameterError(key, value, 'each value must be a whole number')
            value = int(value)
        else:
            value = float(value)
            if not math.isfinite(value):
                raise ParameterError(key, value, 'each value must be finite')
        if self.minimum is not None and (value <= self.minimum if self.exclusive else value < self.minimum):
            raise ParameterError(key, value, f"each value must be {'>' if self.exclusive else '>='} {self.minimum:g}")
        return value


AXES = {a.name: a for a in (
    Axis('law', 'choice', 'skyhook_on_off', 'control law of the replica (the controller\'s `law`)',
         choices=tuple(law_names())),
    Axis('delay_model', 'choice', 'paper', 'delay model (paper, force, coefficient) or passive (no controller)',
         choices=MODEL_NAMES),
    Axis('tau_s', 'float', 0.01, 'transport delay, s (the replica rounds it to whole control periods)', minimum=0.0),
    Axis('period_s', 'float', 0.001, 'control period h of the replica, s', minimum=0.0, exclusive=True),
    Axis('delay_jitter_s', 'float', 0.0, 'replica: extra random delay, uniform in [0, jitter], s', minimum=0.0),
    Axis('delay_seed', 'int', 0, 'replica: seed of the jitter draws', minimum=0),
    Axis('road', 'choice', 'harmonic', 'road profile: harmonic (b cos(w t)) or iso8608 (random road)', choices=ROADS),
    Axis('freq_hz', 'float', None, 'excitation frequency, Hz (harmonic road; required with it)', minimum=0.0,
         exclusive=True, road='harmonic'),
    Axis('road_amplitude_m', 'float', 0.01, 'road amplitude b, m (harmonic road)', minimum=0.0, exclusive=True,
         road='harmonic'),
    Axis('road_class', 'choice', 'C', 'ISO 8608 road class A ... H (iso8608 road)',
         choices=tuple(ISO8608_CLASS_GD_N0_M3), road='iso8608'),
    Axis('speed_mps', 'float', 20.0, 'vehicle speed, m/s (iso8608 road)', minimum=0.0, exclusive=True,
         road='iso8608'),
    Axis('road_seed', 'int', 0, 'seed of the random road\'s phases (iso8608 road)', minimum=0, road='iso8608'),
)}

#: computation -> (what it is, its output columns and their types: 'f' float, 'b' bool, 's' text)
COMPUTES = {
    'averaging': ('first-order averaging: steady state continued along the chunk\'s frequencies, slow-flow stability',
                  {'averaging_transmissibility': 'f', 'averaging_max_real_eig_per_s': 'f',
                   'averaging_stable': 'b', 'averaging_converged': 'b'}),
    'dde_steady': ('delayed numerics, steady protocol (run until periodic)',
                   {'dde_steady_transmissibility_max': 'f', 'dde_steady_transmissibility_h1': 'f',
                    'dde_steady_periodic': 'b', 'dde_steady_sliding_fraction': 'f', 'dde_steady_simulated_s': 'f'}),
    'dde_paper': ('delayed numerics, the paper\'s protocol (fixed duration, last window measured)',
                  {'dde_paper_transmissibility_max': 'f', 'dde_paper_transmissibility_h1': 'f',
                   'dde_paper_periodic': 'b', 'dde_paper_sliding_fraction': 'f'}),
    'stability': ('averaging, Floquet and from-rest verdicts (skyhook-stability\'s per-point computation)',
                  {'averaging_max_real_eig_per_s': 'f', 'averaging_stable': 'b', 'averaging_converged': 'b',
                   'averaging_transmissibility': 'f', 'floquet_max_modulus': 'f',
                   'floquet_max_modulus_half_step': 'f', 'floquet_stable': 'b', 'floquet_converged': 'b',
                   'floquet_orbit': 's', 'from_rest_outcome': 's', 'from_rest_transmissibility_h1': 'f',
                   'consistent': 'b', 'averaging_wrong': 'b'}),
    'replica': ('the discretized rig (replica.simulate, the live rig\'s floats) with its ride metrics over the window',
                {'replica_weighted_body_accel_rms_mps2': 'f', 'replica_body_accel_rms_mps2': 'f',
                 'replica_stroke_rms_m': 'f', 'replica_dynamic_tyre_load_rms_ratio': 'f',
                 'replica_body_transmissibility_h1': 'f', 'replica_tau_effective_s': 'f'}),
}
#: computations of the continuous-time numerics: harmonic road, no law or control period
NUMERICS = ('averaging', 'dde_steady', 'dde_paper', 'stability')

#: setting -> (default, check kind, doc)
SETTINGS = {
    'chunk_points': (16, 'count', 'most points per chunk (a chunk: one line along freq_hz, the unit of work)'),
    'dde_max_step_s': (1e-3, 'positive', 'largest step h of the delayed numerics, s'),
    'dde_min_steps_per_period': (64, 'count', 'least steps per period of the delayed numerics'),
    'paper_duration_s': (300.0, 'positive', 'dde_paper: simulated time, s'),
    'paper_measure_s': (100.0, 'positive', 'dde_paper: measured window at the end, s (< paper_duration_s)'),
    'steady_max_duration_s': (4000.0, 'positive', 'dde_steady: give up (not periodic) after this time, s'),
    'from_rest_duration_s': (300.0, 'positive', 'stability: longest simulation from rest, s'),
    'half_step': (True, 'bool', 'stability: also compute the Floquet multipliers at h/2 (the convergence check)'),
    'replica_duration_s': (20.0, 'positive', 'replica: simulated time, s'),
    'replica_measure_s': (10.0, 'positive', 'replica: ride metrics over the last this many s (<= replica_duration_s)'),
    'replica_substeps': (2, 'count', 'replica: RK4 sub-steps per control period'),
}

PLOT_KINDS = {
    'heatmap': 'value over the (x, y) plane, one panel per value of `facet`',
    'curve': 'value (a column or a list of columns) against x, one line per value of `series`',
    'stability_map': 'skyhook-stability\'s three-panel map (averaging, Floquet, from rest), one per delay model',
}
PLOT_KEYS = {'kind', 'name', 'x', 'y', 'value', 'facet', 'series', 'where', 'log_y'}
TOP_KEYS = {
    'name': 'campaign name (text; default: the file name)',
    'axes': 'the grid: axis name -> a value, a list of values or {start, stop, num} (num values, ends included)',
    'compute': f"what to compute at each point: a list of {', '.join(COMPUTES)}",
    'settings': 'numerics and chunking settings (below)',
    'vehicle': f"quarter-car parameters ({', '.join(QuarterCarParams.field_names())}); default the paper's",
    'plots': 'figures drawn from the table (below)',
}


@dataclass
class Campaign:
    """A checked campaign: its axes' values, computations, settings, vehicle and plots."""

    name: str
    axes: dict
    compute: tuple
    settings: dict
    vehicle: dict
    plots: list
    source: dict = field(default_factory=dict, repr=False)

    @property
    def params(self) -> QuarterCarParams:
        return QuarterCarParams(**self.vehicle)

    def fingerprint(self) -> str:
        """Hash of everything that decides the table's numbers (not the name or the plots)."""
        return _digest({'axes': self.axes, 'compute': list(self.compute), 'settings': self.settings,
                        'vehicle': self.vehicle})

    def output_columns(self) -> dict:
        """Output column -> type of the requested computations, in order."""
        out = {}
        for name in self.compute:
            out.update(COMPUTES[name][1])
        return out

    def points(self) -> list[dict]:
        """Every point (axis name -> value, None for another road's axes), in grid order."""
        points = []
        common = [a for a in AXES if AXES[a].road is None and a != 'road']
        for road in self.axes['road']:
            own = [a for a in AXES if AXES[a].road == road]
            names = common + own
            for values in itertools.product(*(self.axes[a] for a in names)):
                point = {a: None for a in AXES}
                point.update(zip(names, values))
                point['road'] = road
                points.append(point)
        return points

    def chunks(self) -> list[dict]:
        """The units of work: {'chunk_id', 'points': [{'point_index', 'point_id', axis values}]}."""
        lines: dict = {}
        for index, point in enumerate(self.points()):
            key = json.dumps({a: v for a, v in point.items() if a != 'freq_hz'}, sort_keys=True)
            lines.setdefault(key, []).append({'point_index': index, 'point_id': point_id(point), **point})
        size = self.settings['chunk_points']
        chunks = []
        for line in lines.values():
            for start in range(0, len(line), size):
                pts = line[start:start + size]
                chunks.append({'chunk_id': _digest([p['point_id'] for p in pts]), 'points': pts})
        return chunks


def point_id(point: dict) -> str:
    """Stable id of a point: a hash of its axis values (canonical JSON)."""
    return _digest({a: point[a] for a in sorted(AXES)})


def _digest(obj) -> str:
    return hashlib.sha256(json.dumps(obj, sort_keys=True, separators=(',', ':')).encode()).hexdigest()[:16]


def _require_mapping(key, value):
    if not isinstance(value, dict):
        raise ParameterError(key, value, 'must be a mapping')
    return value


def _unknown(key_prefix, given, allowed):
    for name in given:
        if name not in allowed:
            raise ParameterError(f'{key_prefix}{name}', given[name],
                                 f"is not a key here (allowed: {', '.join(sorted(allowed))})")


def _axis_values(name: str, raw) -> list:
    axis = AXES[name]
    key = f'axes.{name}'
    if isinstance(raw, dict):
        _unknown(f'{key}.', raw, ('start', 'stop', 'num'))
        missing = [k for k in ('start', 'stop', 'num') if k not in raw]
        if missing:
            raise ParameterError(key, raw, 'a range needs start, stop and num')
        if axis.kind == 'choice':
            raise ParameterError(key, raw, 'a range needs a numeric axis: list the values')
        num = raw['num']
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            raise ParameterError(f'{key}.num', num, 'must be a whole number >= 1')
        start, stop = (axis.check(f'{key}.{k}', raw[k]) for k in ('start', 'stop'))
        values = np.linspace(start, stop, num).tolist()
        if axis.kind == 'int':
            values = [int(round(v)) for v in values]
    elif isinstance(raw, list):
        values = raw
    else:
        values = [raw]
    if not values:
        raise ParameterError(key, raw, 'must hold at least one value')
    checked = [axis.check(key, v) for v in values]
    if len(set(checked)) != len(checked):
        raise ParameterError(key, raw, 'must not repeat a value')
    return checked


def _setting(name, value):
    default, kind, _ = SETTINGS[name]
    key = f'settings.{name}'
    if kind == 'bool':
        if not isinstance(value, bool):
            raise ParameterError(key, value, 'must be true or false')
        return value
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(key, value, 'must be a number')
    if kind == 'count':
        if int(value) != value or value < 1:
            raise ParameterError(key, value, 'must be a whole number >= 1')
        return int(value)
    if not (math.isfinite(value) and value > 0):
        raise ParameterError(key, value, 'must be a finite number > 0')
    return float(value)


def _check_plot(i, plot, campaign):
    key = f'plots[{i}]'
    _require_mapping(key, plot)
    _unknown(f'{key}.', plot, PLOT_KEYS)
    kind = plot.get('kind')
    if kind not in PLOT_KINDS:
        raise ParameterError(f'{key}.kind', kind, f"must be one of {', '.join(PLOT_KINDS)}")
    outputs = campaign.output_columns()
    if kind == 'stability_map':
        if 'stability' not in campaign.compute:
            raise ParameterError(f'{key}.kind', kind, 'needs stability in compute')
        return {'kind': kind, 'name': str(plot.get('name', f'stability_map_{i}'))}
    needed = ('x', 'value', 'y') if kind == 'heatmap' else ('x', 'value')
    for name in needed:
        if name not in plot:
            raise ParameterError(f'{key}.{name}', None, f'is needed by a {kind} plot')
    for name in ('x', 'y', 'facet', 'series'):
        if name in plot and plot[name] not in AXES:
            raise ParameterError(f'{key}.{name}', plot[name], f"must be an axis ({', '.join(AXES)})")
    values = plot['value'] if isinstance(plot['value'], list) and kind == 'curve' else [plot['value']]
    for value in values:
        if value not in outputs:
            raise ParameterError(f'{key}.value', value,
                                 f"must be an output of the computations ({', '.join(outputs) or 'none'})")
    where = _require_mapping(f'{key}.where', plot.get('where', {}))
    for name, value in where.items():
        if name not in AXES:
            raise ParameterError(f'{key}.where.{name}', value, f"must be an axis ({', '.join(AXES)})")
        if AXES[name].check(f'{key}.where.{name}', value) not in campaign.axes[name]:
            raise ParameterError(f'{key}.where.{name}', value, f'must be one of the axis values {campaign.axes[name]}')
    used = {plot[n] for n in ('x', 'y', 'facet', 'series') if n in plot} | set(where)
    for name, axis_values in campaign.axes.items():
        if len(axis_values) > 1 and name not in used and name != 'road':
            raise ParameterError(f'{key}.where', dict(where),
                                 f'must fix the axis {name} (it has {len(axis_values)} values) or plot it')
    if len(campaign.axes['road']) > 1 and 'road' not in used:
        raise ParameterError(f'{key}.where', dict(where), 'must fix the axis road (it has 2 values) or plot it')
    checked = {'kind': kind, 'name': str(plot.get('name', f'{kind}_{i}')), 'x': plot['x'], 'value': values,
               'where': {n: AXES[n].check(n, v) for n, v in where.items()},
               'log_y': bool(plot.get('log_y', False))}
    for name in ('y', 'facet', 'series'):
        if name in plot:
            checked[name] = plot[name]
    return checked


def parse_campaign(data, name: str = 'campaign') -> Campaign:
    """Check a campaign's parsed YAML; ParameterError names the first bad key."""
    _require_mapping('campaign', data)
    _unknown('', data, TOP_KEYS)
    axes_raw = _require_mapping('axes', data.get('axes', {}))
    _unknown('axes.', axes_raw, AXES)
    axes = {a: _axis_values(a, axes_raw[a]) if a in axes_raw else [AXES[a].default] for a in AXES}
    if 'harmonic' in axes['road'] and 'freq_hz' not in axes_raw:
        raise ParameterError('axes.freq_hz', None, 'is needed with the harmonic road')
    for a in AXES:
        if AXES[a].road and a in axes_raw and AXES[a].road not in axes['road']:
            raise ParameterError(f'axes.{a}', axes_raw[a], f'belongs to the {AXES[a].road} road, which axes.road lacks')
    compute = data.get('compute')
    if not isinstance(compute, list) or not compute:
        raise ParameterError('compute', compute, f"must be a non-empty list of {', '.join(COMPUTES)}")
    for c in compute:
        if c not in COMPUTES:
            raise ParameterError('compute', c, f"each entry must be one of {', '.join(COMPUTES)}")
    if len(set(compute)) != len(compute):
        raise ParameterError('compute', compute, 'must not repeat an entry')
    if 'stability' in compute and 'averaging' in compute:
        raise ParameterError('compute', 'averaging', 'is part of stability: list one of them')
    numerics = [c for c in compute if c in NUMERICS]
    if numerics and 'iso8608' in axes['road']:
        raise ParameterError('axes.road', 'iso8608', f'{numerics[0]} needs the harmonic road')
    if 'stability' in compute and 'passive' in axes['delay_model']:
        raise ParameterError('axes.delay_model', 'passive', 'has no stability verdict (compute stability)')
    settings_raw = _require_mapping('settings', data.get('settings', {}))
    _unknown('settings.', settings_raw, SETTINGS)
    settings = {s: _setting(s, settings_raw[s]) if s in settings_raw else SETTINGS[s][0] for s in SETTINGS}
    if settings['paper_measure_s'] >= settings['paper_duration_s']:
        raise ParameterError('settings.paper_measure_s', settings['paper_measure_s'],
                             f"must be < paper_duration_s = {settings['paper_duration_s']:g}")
    if settings['replica_measure_s'] > settings['replica_duration_s']:
        raise ParameterError('settings.replica_measure_s', settings['replica_measure_s'],
                             f"must be <= replica_duration_s = {settings['replica_duration_s']:g}")
    vehicle_raw = _require_mapping('vehicle', data.get('vehicle', {}))
    _unknown('vehicle.', vehicle_raw, QuarterCarParams.field_names())
    try:
        vehicle = {k: getattr(QuarterCarParams(**vehicle_raw), k) for k in QuarterCarParams.field_names()}
    except ParameterError as err:
        raise ParameterError(f'vehicle.{err.name}', err.value, err.allowed) from None
    except TypeError as err:
        raise ParameterError('vehicle', vehicle_raw, str(err)) from None
    campaign = Campaign(name=str(data.get('name', name)), axes=axes, compute=tuple(compute), settings=settings,
                        vehicle=vehicle, plots=[], source=data)
    plots = data.get('plots', [])
    if not isinstance(plots, list):
        raise ParameterError('plots', plots, 'must be a list of plots')
    campaign.plots = [_check_plot(i, p, campaign) for i, p in enumerate(plots)]
    return campaign


def load_campaign(path) -> Campaign:
    """Read and check a campaign file; ParameterError names the first bad key."""
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as err:
        raise ParameterError('CAMPAIGN', str(path), f'cannot be read ({err.strerror})') from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, 'problem_mark', None)
        where = f' at line {mark.line + 1}' if mark else ''
        raise ParameterError('CAMPAIGN', str(path), f'is not valid YAML{where}') from None
    return parse_campaign(data, name=path.stem)


def schema_markdown() -> str:
    """The campaign file's keys as Markdown tables (docs/campaigns.md is generated from it)."""
    lines = ['| key | meaning |', '| --- | --- |']
    lines += [f'| `{k}` | {v} |' for k, v in TOP_KEYS.items()]
    lines += ['', 'Axes (`axes.NAME`; an axis left out takes its default):', '',
              '| axis | values | default | meaning |', '| --- | --- | --- | --- |']
    for a in AXES.values():
        if a.kind == 'choice':
            kind = ', '.join(a.choices)
        else:
            bound = '' if a.minimum is None else f" {'>' if a.exclusive else '>='} {a.minimum:g}"
            kind = f"{'whole number' if a.kind == 'int' else 'number'}{bound}"
        default = 'required' if a.default is None else f'`{a.default}`'
        lines.append(f'| `{a.name}` | {kind} | {default} | {a.doc} |')
    lines += ['', 'Computations (`compute`) and the columns each adds to the table:', '',
              '| compute | what | columns |', '| --- | --- | --- |']
    for c, (doc, cols) in COMPUTES.items():
        lines.append(f"| `{c}` | {doc} | {', '.join(f'`{n}`' for n in cols)} |")
    lines += ['', 'Settings (`settings.NAME`):', '', '| setting | default | meaning |', '| --- | --- | --- |']
    lines += [f'| `{s}` | `{d}` | {doc} |' for s, (d, _, doc) in SETTINGS.items()]
    lines += ['', f"Plots (`plots`: a list; keys {', '.join(f'`{k}`' for k in sorted(PLOT_KEYS))}):", '',
              '| kind | draws |', '| --- | --- |']
    lines += [f'| `{k}` | {v} |' for k, v in PLOT_KINDS.items()]
    return '\n'.join(lines) + '\n'
