"""The paper_figures command: bad input gets one line and a non-zero exit; --quick writes everything."""

import csv
import json
import math

import pytest

from skyhook_analysis.report import paper_figures


@pytest.mark.parametrize('argv, name', [
    (['--tau-s', '-0.01'], 'tau_s'),
    (['--freqs-hz', '1,0,3'], 'freqs_hz'),
    (['--freqs-hz', ','], 'freqs_hz'),
    (['--zeta-min', '0.3', '--zeta-max', '0.2'], 'zeta_min'),
    (['--road-amplitude-m', '0'], 'road_amplitude_m'),
])
def test_bad_input_is_one_line_naming_the_parameter(argv, name, capsys, tmp_path):
    code = paper_figures.main(argv + ['--out', str(tmp_path / 'never')])
    err = capsys.readouterr().err.strip()
    assert code != 0
    assert len(err.splitlines()) == 1 and f"'{name}'" in err and err.startswith('paper_figures: error:')
    assert not (tmp_path / 'never').exists()


def test_unknown_delay_model_is_rejected_by_the_parser(capsys):
    with pytest.raises(SystemExit) as info:
        paper_figures.main(['--delay-model', 'late'])
    assert info.value.code != 0


@pytest.mark.slow
def test_quick_run_writes_every_figure_and_curve(tmp_path):
    out = tmp_path / 'paper'
    assert paper_figures.main(['--quick', '--out', str(out), '--delay-model', 'force']) == 0
    for name in ('fig2_averaging_vs_numerics', 'fig3_skyhook_vs_passive_averaging',
                 'fig4_skyhook_vs_passive_numerics', 'fig5_stability_vs_tau', 'fig6_stability_map',
                 'fig7_floquet_vs_tau', 'fig7_floquet_map'):
        png = out / f'{name}.png'
        assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b'\x89PNG'
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['delay_model'] == 'force' and summary['tau_s'] == 0.01
    assert summary['averaging_all_converged']
    with open(out / 'fig2_averaging.csv') as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 40 and all(math.isfinite(float(r['transmissibility'])) for r in rows)
    with open(out / 'fig7_floquet_5Hz.csv') as handle:
        assert len(list(csv.DictReader(handle))) == 2
