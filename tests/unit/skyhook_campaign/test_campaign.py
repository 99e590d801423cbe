"""Campaigns in one process: the file's checks, points and ids, resume, errors, the CLI, one code path."""

from __future__ import annotations

import math

import numpy as np
import pyarrow.parquet as pq
import pytest
import yaml
from threadpoolctl import threadpool_limits

from skyhook_analysis.numerics.stability import ROW_COLUMNS, StabilityOptions, stability_map
from skyhook_campaign import cli, parse_campaign, point_id, run_campaign, runner
from skyhook_campaign.spec import COMPUTES
from skyhook_common.errors import EXIT_BAD_PARAMETER
from skyhook_common.vehicle import QuarterCarParams

SHORT = {'paper_duration_s': 2.0, 'paper_measure_s': 1.0, 'steady_max_duration_s': 10.0,
         'from_rest_duration_s': 5.0, 'replica_duration_s': 0.5, 'replica_measure_s': 0.25}


def small(**overrides) -> dict:
    data = {'axes': {'delay_model': ['paper', 'force'], 'tau_s': [0.0, 0.02], 'freq_hz': [2.0, 5.0, 10.6]},
            'compute': ['averaging', 'dde_paper'], 'settings': {**SHORT, 'chunk_points': 2}}
    data.update(overrides)
    return data


def test_points_cover_the_product_of_the_axes_with_stable_ids_and_fixed_chunks():
    campaign = parse_campaign(small())
    points = campaign.points()
    assert len(points) == 12
    assert len({point_id(p) for p in points}) == 12
    again = parse_campaign(yaml.safe_load(yaml.safe_dump(small())))
    assert [point_id(p) for p in again.points()] == [point_id(p) for p in points]
    chunks = campaign.chunks()
    # one line (tau, model fixed) of 3 frequencies in chunks of at most 2: 2 chunks per line
    assert [len(c['points']) for c in chunks] == [2, 1] * 4
    assert all(len({(p['delay_model'], p['tau_s']) for p in c['points']}) == 1 for c in chunks)


def test_ranges_expand_to_num_values_ends_included():
    campaign = parse_campaign(small(axes={'tau_s': {'start': 0.0, 'stop': 0.2, 'num': 5}, 'freq_hz': 3.0}))
    assert campaign.axes['tau_s'] == [0.0, 0.05, 0.1, 0.15000000000000002, 0.2]
    assert campaign.axes['freq_hz'] == [3.0]


def test_road_axes_combine_only_with_their_road():
    campaign = parse_campaign({'axes': {'road': ['harmonic', 'iso8608'], 'freq_hz': [2.0, 3.0],
                                        'road_class': ['A', 'C'], 'speed_mps': [10.0]}, 'compute': ['replica']})
    points = campaign.points()
    assert len(points) == 2 + 2
    assert all(p['road_class'] is None for p in points if p['road'] == 'harmonic')
    assert all(p['freq_hz'] is None for p in points if p['road'] == 'iso8608')


BAD = [
    ({'axes': {'tau_s': [0.0], 'freq_hz': [1.0], 'colour': [1]}}, 'axes.colour'),
    ({'axes': {'tau_s': [-0.1], 'freq_hz': [1.0]}}, 'axes.tau_s'),
    ({'axes': {'tau_s': {'start': 0, 'stop': 1}, 'freq_hz': [1.0]}}, 'axes.tau_s'),
    ({'axes': {'freq_hz': [1.0], 'delay_model': ['bogus']}}, 'axes.delay_model'),
    ({'axes': {'freq_hz': None}}, 'axes.freq_hz'),
    ({'compute': ['floquet']}, 'compute'),
    ({'settings': {'chunk_size': 3}}, 'settings.chunk_size'),
    ({'settings': {'paper_duration_s': 0}}, 'settings.paper_duration_s'),
    ({'vehicle': {'m2': -1.0}}, 'vehicle.m2'),
    ({'plots': [{'kind': 'heatmap', 'x': 'tau_s', 'y': 'freq_hz', 'value': 'nope', 'facet': 'delay_model'}]},
     'plots[0].value'),
    ({'plots': [{'kind': 'curve', 'x': 'freq_hz', 'value': 'dde_paper_transmissibility_max'}]}, 'plots[0].where'),
    ({'speed': 3}, 'speed'),
]


@pytest.mark.parametrize('override, key', BAD, ids=[k for _, k in BAD])
def test_a_bad_campaign_file_is_one_line_naming_the_key_and_exit_2(tmp_path, capsys, override, key):
    data = small()
    for name, value in override.items():
        if isinstance(value, dict) and name in data:
            value = {k: v for k, v in {**data[name], **value}.items() if v is not None}
        data[name] = value
    path = tmp_path / 'bad.yaml'
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / 'out'
    code = cli.main([str(path), '--out', str(out), '--workers', '0'])
    stdout, stderr = capsys.readouterr()
    assert code == EXIT_BAD_PARAMETER
    assert stdout == ''
    assert len(stderr.strip().splitlines()) == 1 and f"'{key}'" in stderr
    assert not out.exists()


def test_a_file_that_is_not_yaml_and_bad_arguments_are_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / 'c.yaml'
    path.write_text('axes: [unclosed\n')
    for argv, name in (([str(path), '--out', str(tmp_path / 'o')], 'CAMPAIGN'),
                       ([str(path), '--out', str(tmp_path / 'o'), '--workers', '-1'], '--workers'),
                       ([str(path), '--out', str(tmp_path / 'o'), '--scheduler', 'localhost'], '--scheduler')):
        assert cli.main(argv) == EXIT_BAD_PARAMETER
        err = capsys.readouterr().err
        assert len(err.strip().splitlines()) == 1 and name in err


def test_a_folder_of_another_campaign_is_refused(tmp_path):
    run_campaign(parse_campaign(small(compute=['averaging'])), tmp_path)
    with pytest.raises(Exception, match="'--out'"):
        run_campaign(parse_campaign(small(compute=['averaging'], settings={**SHORT, 'chunk_points': 3})), tmp_path)


class _Interrupt(Exception):
    pass


def _counting(monkeypatch):
    evaluated = []
    original = runner.evaluate_chunk

    def counting(job, chunk, numba_threads=None):
        evaluated.extend(p['point_id'] for p in chunk['points'])
        return original(job, chunk, numba_threads)

    monkeypatch.setattr(runner, 'evaluate_chunk', counting)
    return evaluated


def test_a_resumed_campaign_computes_only_the_missing_points(tmp_path, monkeypatch, differences):
    campaign = parse_campaign(small())
    full = run_campaign(campaign, tmp_path / 'full')
    assert (full.total, full.computed, full.errors) == (12, 12, 0)

    def stop_after_two_chunks(done):
        if done >= 3:
            raise _Interrupt
    with pytest.raises(_Interrupt):
        run_campaign(campaign, tmp_path / 'cut', on_chunk=stop_after_two_chunks)
    evaluated = _counting(monkeypatch)
    resumed = run_campaign(campaign, tmp_path / 'cut')
    assert (resumed.skipped, resumed.computed) == (3, 9)
    assert len(evaluated) == 9 and len(set(evaluated)) == 9
    first = {c['points'][0]['point_id'] for c in campaign.chunks()[:2]}
    assert not first & set(evaluated)
    assert differences(pq.read_table(tmp_path / 'cut' / 'results.parquet'),
                       pq.read_table(tmp_path / 'full' / 'results.parquet')) == []
    evaluated.clear()
    assert run_campaign(campaign, tmp_path / 'cut').computed == 0 and evaluated == []


def test_a_point_that_raises_is_recorded_with_its_error_and_the_rest_goes_on(tmp_path, monkeypatch):
    data = {'axes': {'period_s': [0.001, 0.0010000005], 'freq_hz': [5.0]}, 'compute': ['replica'],
            'settings': SHORT}
    campaign = parse_campaign(data)
    summary = run_campaign(campaign, tmp_path)
    rows = pq.read_table(tmp_path / 'results.parquet').to_pylist()
    assert summary.errors == 1 and len(rows) == 2
    good, bad = rows
    assert good['error'] is None and good['replica_stroke_rms_m'] > 0.0
    assert 'period_s' in bad['error'] and bad['replica_stroke_rms_m'] is None
    evaluated = _counting(monkeypatch)
    assert run_campaign(campaign, tmp_path).computed == 0
    assert run_campaign(campaign, tmp_path, retry_errors=True).computed == 1 and evaluated == [bad['point_id']]


def test_the_stability_points_are_skyhook_stabilitys_map():
    taus, freqs = [0.0, 0.075], [5.0, 10.6]
    data = {'axes': {'tau_s': taus, 'freq_hz': freqs}, 'compute': ['stability'],
            'settings': {'from_rest_duration_s': 20.0, 'chunk_points': 2}}
    campaign = parse_campaign(data)
    rows = [r for c in campaign.chunks() for r in runner.evaluate_chunk(runner._job(campaign), c)]
    with threadpool_limits(limits=1):
        verdicts = stability_map(QuarterCarParams(), 'paper', taus, freqs,
                                 options=StabilityOptions(from_rest_duration_s=20.0))
    cols = verdicts.as_columns()
    for i, row in enumerate(rows):
        for name in (*ROW_COLUMNS, 'consistent', 'averaging_wrong', 'floquet_stable'):
            want = cols[name][i]
            want = want.item() if isinstance(want, np.generic) else want
            got = int(row[name]) if isinstance(row[name], bool) else row[name]
            assert got == want or (isinstance(want, float) and math.isnan(want) and math.isnan(got)), name


def test_the_cli_writes_the_table_csv_and_plots(tmp_path, capsys):
    data = small(compute=['averaging', 'dde_paper'], plots=[
        {'kind': 'heatmap', 'name': 'map', 'x': 'tau_s', 'y': 'freq_hz', 'value': 'averaging_max_real_eig_per_s',
         'facet': 'delay_model'},
        {'kind': 'curve', 'name': 'curves', 'x': 'freq_hz', 'value': ['dde_paper_transmissibility_max'],
         'series': 'tau_s', 'where': {'delay_model': 'paper'}}])
    path = tmp_path / 'c.yaml'
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / 'out'
    assert cli.main([str(path), '--out', str(out), '--workers', '0', '--csv', '--plot']) == 0
    stdout, stderr = capsys.readouterr()
    assert '12 points (0 already there, 12 computed, 0 with an error)' in stdout
    assert '12/12 points' in stderr and 'points/s' in stderr and 'ETA' in stderr
    table = pq.read_table(out / 'results.parquet')
    assert table.num_rows == 12
    assert {'tau_s', 'delay_model', 'freq_hz', 'law', 'period_s', *COMPUTES['dde_paper'][1]} <= set(table.column_names)
    lines = (out / 'results.csv').read_text().splitlines()
    assert len(lines) == 13 and lines[0].startswith('point_index,point_id,')
    assert (out / 'plots' / 'map.png').stat().st_size > 10000 and (out / 'plots' / 'curves.png').exists()


def test_the_example_campaigns_are_valid():
    from pathlib import Path

    from skyhook_campaign import load_campaign
    folder = Path(__file__).resolve().parents[3] / 'ros2_ws' / 'src' / 'skyhook_campaign' / 'campaigns'
    names = {path.stem: load_campaign(path) for path in folder.glob('*.yaml')}
    assert {'stability_map', 'control_rate_wheel_hop', 'law_road_speed', 'paper_fig5_fig6',
            'transmissibility_dense'} <= set(names)
    assert names['stability_map'].axes['delay_model'] == ['paper', 'force', 'coefficient']
    assert all(campaign.plots for campaign in names.values())
