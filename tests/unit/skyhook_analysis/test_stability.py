"""Stability verdicts: Floquet on sliding orbits, consistency with simulation, the CLI."""

import json

import numpy as np
import pytest

from skyhook_analysis import stability_cli
from skyhook_analysis.numerics import _dde_kernel as kernel
from skyhook_analysis.numerics.dde import DdeOptions, floquet_multipliers, simulate_dde_batch
from skyhook_analysis.numerics.models import DamperLaw
from skyhook_analysis.numerics.stability import StabilityOptions, stability_map, stability_point
from skyhook_common.errors import EXIT_BAD_PARAMETER
from skyhook_common.vehicle import QuarterCarParams

PAPER = QuarterCarParams()
SLIDING = DamperLaw('paper', 0.075)


def test_floquet_on_the_sliding_orbit_is_stable_and_converges_with_the_step():
    # 10.6 Hz, tau = 75 ms: about a third of each period slides.
    res = floquet_multipliers(PAPER, SLIDING, [10.6], 0.01)
    quarter = floquet_multipliers(PAPER, SLIDING, [10.6], 0.01,
                                  DdeOptions(max_step_s=2.5e-4, min_steps_per_period=256), half_step=False)
    assert res.periodic[0] and res.stable[0] and res.converged[0]
    assert abs(res.max_modulus[0] - quarter.max_modulus[0]) < 1e-2
    assert abs(res.max_modulus_half_step[0] - quarter.max_modulus[0]) < 1e-2
    sim = simulate_dde_batch(PAPER, SLIDING, [10.6], 0.01, DdeOptions(protocol='steady'))
    assert sim.periodic[0] and sim.sliding_fraction[0] > 0.2


def test_floquet_on_the_sliding_orbit_does_not_depend_on_the_finite_difference_step():
    # A perturbation that flipped a discrete decision would give a column of jump / eps.
    coarse = floquet_multipliers(PAPER, SLIDING, [10.6], 0.01, relative_eps=1e-5, half_step=False)
    fine = floquet_multipliers(PAPER, SLIDING, [10.6], 0.01, relative_eps=1e-8, half_step=False)
    assert coarse.max_modulus[0] == pytest.approx(fine.max_modulus[0], abs=1e-4)


def test_setting_a_map_state_keeps_the_sliding_mode():
    sim = simulate_dde_batch(PAPER, SLIDING, [10.6], 0.01, DdeOptions(protocol='steady', initial='passive'))
    _, hxs, hds, sts, ks, ring = sim._final
    hx, hd, st, k = hxs[0, :ring[0]].copy(), hds[0, :ring[0]].copy(), sts[0].copy(), int(ks[0])
    assert st[0] != kernel.FREE  # the period ends inside a sliding segment
    kernel.set_map_state(hx, hd, k, st, kernel.map_state(hx, hd, k))
    assert st[0] == sts[0, 0]


def test_the_half_step_disagreement_is_flagged(monkeypatch):
    from skyhook_analysis.numerics import dde
    monkeypatch.setattr(dde, 'FLOQUET_TOL', 0.0)
    res = floquet_multipliers(PAPER, SLIDING, [10.6], 0.01)
    assert not res.converged[0]
    assert any('not converged' in m for m in res.messages)


def test_no_response_that_settles_from_rest_is_called_unstable():
    taus = np.array([0.0, 0.01, 0.075, 0.1])
    freqs = np.array([2.0, 6.0, 10.6, 14.0, 18.0])
    v = stability_map(PAPER, 'paper', taus, freqs)
    periodic = v.from_rest_outcome == 'periodic'
    assert v.floquet_max_modulus.shape == (4, 5)
    assert periodic.sum() >= 10
    assert np.all(v.floquet_orbit[periodic] == 'rest')
    assert np.all(v.floquet_max_modulus[periodic] < 1.0)
    assert np.all(v.floquet_max_modulus_half_step[periodic] < 1.0)
    assert np.all(v.floquet_converged[periodic])
    assert np.all(v.consistent)


def test_a_stable_orbit_beside_a_growing_response_from_rest_is_reported_as_both():
    v = stability_point(PAPER, 'paper', 0.45, 10.6)
    assert v['from_rest']['outcome'] == 'growing'
    assert v['from_rest']['transmissibility_h1'] is None
    assert v['floquet']['orbit'] == 'passive'
    assert v['floquet']['stable'] and v['floquet']['converged']
    assert v['consistent']


def _run_cli(capsys, argv):
    code = stability_cli.main(argv)
    out, err = capsys.readouterr()
    return code, out, err


@pytest.mark.parametrize('model, tau_s, freq_hz', [('paper', 0.075, 10.6), ('force', 0.01, 5.0), ('paper', 0.0, 2.0)])
def test_cli_json_is_the_library_verdict(capsys, model, tau_s, freq_hz):
    code, out, _ = _run_cli(capsys, ['--model', model, '--tau-s', str(tau_s), '--freq-hz', str(freq_hz), '--json'])
    assert code == 0
    got = json.loads(out)
    for key in ('averaging', 'floquet', 'from_rest'):
        assert key in got
    assert set(got['averaging']) >= {'max_real_eig_per_s', 'stable'}
    assert set(got['floquet']) >= {'max_modulus', 'max_modulus_half_step', 'stable', 'converged'}
    assert set(got['from_rest']) >= {'outcome', 'transmissibility_h1'}
    assert got == json.loads(json.dumps(stability_point(PAPER, model, tau_s, freq_hz)))


def test_cli_table_names_the_three_verdicts(capsys):
    code, out, _ = _run_cli(capsys, ['--tau-s', '0.075', '--freq-hz', '10.6'])
    assert code == 0
    assert 'averaging' in out and 'Floquet' in out and 'from rest   periodic' in out


def test_cli_compensation_is_the_librarys_compensated_verdict(capsys):
    from skyhook_controller.compensation import CompensationConfig
    argv = ['--model', 'force', '--tau-s', '0.03', '--freq-hz', '11', '--compensation', 'predictor',
            '--compensation-road', 'held', '--from-rest-duration-s', '20']
    code, out, _ = _run_cli(capsys, [*argv, '--json'])
    assert code == 0
    got = json.loads(out)
    options = StabilityOptions(from_rest_duration_s=20.0)
    compensated = stability_point(PAPER, 'force', 0.03, 11.0, options=options,
                                  compensation=CompensationConfig('predictor', road='held'))
    plain = stability_point(PAPER, 'force', 0.03, 11.0, options=options)
    assert got == json.loads(json.dumps(compensated)) and got['compensation'].startswith('predictor(road=held')
    assert got['floquet']['stable'] and not plain['floquet']['stable']      # 30 ms: the plain loop hops
    code, out, _ = _run_cli(capsys, argv)
    assert code == 0 and 'compensation predictor(road=held' in out.splitlines()[0]


def test_cli_map_writes_the_csv_and_the_figure(capsys, tmp_path):
    code, out, err = _run_cli(capsys, ['--map', '--tau-s-range', '0', '0.01', '2', '--freq-hz-range', '2', '6', '2',
                                       '--out', str(tmp_path)])
    assert code == 0
    rows = (tmp_path / 'stability_map.csv').read_text().splitlines()
    assert len(rows) == 5 and rows[0].startswith('tau_s,freq_hz,')
    assert (tmp_path / 'stability_map.png').stat().st_size > 10000
    assert 'tau 2/2' in err and 'wrote' in out


@pytest.mark.parametrize('argv, name', [
    (['--tau-s', '-1'], 'tau_s'),
    (['--model', 'bogus'], 'model'),
    (['--model', 'passive'], 'model'),
    (['--freq-hz', '0'], 'freq_hz'),
    (['--tau-s', 'abc'], '--tau-s'),
    (['--map', '--freq-hz-range', '5', '1', '3'], 'freq_hz_range'),
    (['--compensation', 'bogus'], 'compensation'),
    (['--model', 'paper', '--compensation', 'predictor'], 'compensation'),
    (['--compensation', 'phase_lead', '--phase-lead-pole-ratio', '2'], 'phase_lead_pole_ratio'),
])
def test_cli_bad_arguments_are_one_line_and_exit_2(capsys, argv, name):
    code, out, err = _run_cli(capsys, argv)
    assert code == EXIT_BAD_PARAMETER
    assert out == ''
    assert len(err.strip().splitlines()) == 1 and name in err


def test_bad_stability_options_are_parameter_errors():
    from skyhook_common.errors import ParameterError
    with pytest.raises(ParameterError):
        StabilityOptions(from_rest_duration_s=0.0)
    with pytest.raises(ParameterError):
        stability_point(PAPER, 'paper', -0.1, 5.0)
