"""The report's realized-delay section: the delay each applied command realized, split into
the controller queue's tau, the network and the host's scheduling, its histogram, and the
predictions re-run with the measured delay (no rclpy).

The network's part is what the link is configured to add (netem's delay on each direction:
twice it per round trip; none on loopback or a bare link); the host's scheduling is the
rest of the transport's part. The plant's own lateness (how late it woke for its steps)
is shown beside it: on a loaded machine it is the larger part.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from skyhook_analysis.report.rig_configuration import RigConfiguration, theory_problem

PLANT_STATUS = 'skyhook_plant: plant'
#: a measured mean this far (in control periods) from the effective tau gets its own predictions (as does
#: any late command)
DIFFERENT_PERIODS = 0.5


def network_delay_s(config: RigConfiguration) -> float:
    """Round-trip delay the link is configured to add, s (0 on loopback or without netem)."""
    link = config.parameters.get('link') or {}
    return 2e-3 * float(link.get('delay_ms', 0.0) or 0.0)


def link_label(config: RigConfiguration) -> str:
    link = config.parameters.get('link')
    if not link:
        return 'loopback (controller on this host)'
    return (f'veth link {link.get("rig_address")} <-> {link.get("ecu_address")} (controller in its own network '
            f'namespace), qdisc {link.get("qdisc", "none")}')


def measured_delay_predictions(config: RigConfiguration, freqs_hz, road_amplitude_m: float, summary: dict,
                               with_dde: bool = True) -> dict | None:
    """Averaging (and DDE) predictions at the measured mean realized delay, with the band
    from its 5th and 95th percentiles; None when there is nothing to re-run (also for a
    compensated law: its compensator stays tuned to the configured tau, which the
    references at another delay do not model)."""
    realized = summary['realized']
    if not freqs_hz or not realized['count'] or theory_problem(config) or config.passive \
            or config.law != 'skyhook_on_off' or config.compensation != 'none':
        return None
    from skyhook_analysis.numerics.averaging import predict_transmissibility
    taus = {'mean': realized['mean'], 'p5': realized['p5'], 'p95': realized['p95']}
    out = {'tau_s': taus}
    solved: dict[float, np.ndarray] = {}
    for name, tau in taus.items():
        if tau not in solved:
            solved[tau] = predict_transmissibility(config.vehicle, config.delay_model, tau, list(freqs_hz),
                                                   road_amplitude_m).transmissibility
        out[f'averaging_{name}'] = [float(v) for v in solved[tau]]
    out['dde_mean'] = [math.nan] * len(freqs_hz)
    if with_dde:
        from skyhook_analysis.numerics.dde import DdeOptions, simulate_dde_batch
        from skyhook_analysis.numerics.models import DamperLaw
        law = DamperLaw(model=config.delay_model, tau_s=taus['mean'])
        result = simulate_dde_batch(config.vehicle, law, list(freqs_hz), road_amplitude_m,
                                    DdeOptions(protocol='steady', initial='passive'))
        out['dde_mean'] = [float(v) for v in result.transmissibility_h1]
    return out


def differs_from_tau(config: RigConfiguration, summary: dict) -> bool:
    """The measured delay is not the queue's tau alone: some command was applied late, or
    the mean is half a period or more off (worth predictions of its own)."""
    mean = summary['realized']['mean']
    if not math.isfinite(mean):
        return False
    return summary['transport']['max'] > 0 or abs(mean - config.effective_tau_s) >= DIFFERENT_PERIODS * config.period_s


def _network_note(config: RigConfiguration, network_s: float) -> str:
    if not config.parameters.get('link'):
        return 'loopback: none'
    if network_s:
        return 'the link\'s configured delay per round trip'
    return 'no netem on the link: only its own latency, far below a control period'


def _ms(value: float) -> str:
    return 'n/a' if not isinstance(value, (int, float)) or not math.isfinite(value) else f'{1e3 * value:.3f}'


def section_lines(config: RigConfiguration, summary: dict, node_status: dict, rows, predictions: dict | None,
                  failsafe_events=()) -> list[str]:
    """The report's "Realized delay" section (and the fail-safe's timeline)."""
    lines = ['', '## Realized delay', '', f'Controller link: {link_label(config)}.', '']
    realized, queue, transport = summary['realized'], summary['queue'], summary['transport']
    if config.passive:
        return lines + ['Passive damper: no commands.']
    if config.damper_mode != 'force':
        return lines + [f'Not measured with damper_mode `{config.damper_mode}`: the applied force is the '
                        'coefficient times the stroke velocity, not the command\'s force, so a step cannot be '
                        'matched to its command exactly.']
    lines += [f'Per applied command, from the stamp of the state it was computed from to the sim time at which the '
              f'plant applied it: {summary["applied_matched"]} of {summary["commands"]} commands matched to their '
              f'step ({summary["warmup"]} of the first tau left out: the queue still filling; {realized["count"]} also '
              f'to their source state; {summary["not_applied"]} never applied, e.g. '
              'superseded by a newer one in realtime).', '',
              '| part | count | min | p1 | p5 | p50 | mean | p95 | p99 | max (ms) |',
              '|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|']
    for name, d in (('realized (total)', realized), ('controller queue (tau)', queue),
                    ('transport (network + host scheduling)', transport)):
        lines.append(f'| {name} | {d["count"]} | ' + ' | '.join(_ms(d[k]) for k in
                                                                  ('min', 'p1', 'p5', 'p50', 'mean', 'p95', 'p99',
                                                                   'max')) + ' |')
    network = network_delay_s(config)
    plant = node_status.get(PLANT_STATUS, {})
    lateness = ', '.join(f'{k[len("jitter_"):-2]} {_ms(float(plant[k]))} ms' for k in
                         ('jitter_p50_s', 'jitter_p99_s', 'jitter_max_s') if k in plant)
    lines += ['', f'Split of the mean: controller queue {_ms(queue["mean"])} ms (effective tau '
                  f'{_ms(config.effective_tau_s)} ms); network {_ms(network)} ms ('
              + _network_note(config, network) + '); host scheduling and the rest '
                  f'{_ms(transport["mean"] - network if transport["count"] else math.nan)} ms (whole control periods: '
                  'the plant applies a late answer at its next step). '
              + (f'The plant\'s own lateness at its steps (realtime): {lateness}.' if lateness else
                 'The plant ran in lockstep: it waits for each answer, so the transport adds nothing in sim time.'),
              '', '![realized delay](realized_delay.png)']
    if predictions is not None:
        taus = predictions['tau_s']
        lines += ['', f'Predictions with the measured delay: averaging at the mean {_ms(taus["mean"])} ms, band from '
                      f'its p5 {_ms(taus["p5"])} ms to its p95 {_ms(taus["p95"])} ms, and the DDE at the mean; '
                      'against the live first harmonic.', '',
                  '| f (Hz) | live first harmonic | averaging at tau | averaging at measured mean | band (p5 .. p95) '
                  '| DDE at measured mean | live vs averaging at mean |', '|---:|---:|---:|---:|:---:|---:|---:|']
        for i, r in enumerate(rows):
            mean = predictions['averaging_mean'][i]
            band = sorted((predictions['averaging_p5'][i], predictions['averaging_p95'][i]))
            diff = r['harmonic_ratio'] / mean - 1 if mean else math.nan
            lines.append(f'| {r["freq_hz"]:.4f} | {r["harmonic_ratio"]:.5f} | {r["averaging_ratio"]:.5f} | '
                         f'{mean:.5f} | {band[0]:.5f} .. {band[1]:.5f} | {predictions["dde_mean"][i]:.5f} | '
                         f'{100 * diff:+.2f} % |')
    if failsafe_events:
        lines += ['', 'Fail-safe (from the plant\'s /diagnostics): '
                  + '; '.join(f'{"engaged" if on else "released"} at sim {t:.3f} s' for t, on in failsafe_events)
                  + '.']
    return lines


def plot_histogram(path: Path, config: RigConfiguration, summary: dict) -> None:
    """Bar chart of the realized delays (ms) with tau and the percentiles marked."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    histogram = summary['histogram_s']
    fig, ax = plt.subplots(figsize=(8, 4))
    if histogram:
        delays_ms = np.array([1e3 * float(k) for k in histogram])
        counts = np.array(list(histogram.values()))
        ax.bar(delays_ms, counts, width=0.8 * 1e3 * config.period_s, color='tab:blue')
        ax.set_yscale('log')
        realized = summary['realized']
        for name, value, style in (('effective tau', config.effective_tau_s, 'k--'),
                                   ('p50', realized['p50'], 'g:'), ('p99', realized['p99'], 'r:')):
            ax.axvline(1e3 * value, linestyle=style[1:], color=style[0], label=f'{name} {1e3 * value:.3f} ms')
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, 'no command matched', transform=ax.transAxes, ha='center', color='gray')
    ax.set_xlabel('realized delay per applied command (state stamp to applied), ms')
    ax.set_ylabel('commands')
    ax.set_title(f'realized delay: {link_label(config)}', fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
