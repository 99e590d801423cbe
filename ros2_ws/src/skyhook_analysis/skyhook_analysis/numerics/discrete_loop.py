"""The replica's discretized loop, compiled: the same run at other control rates, fast.

`replica.simulate` runs the live plant's own code (PlantLoop, PlantCore, ControllerCore)
at 25-50 us per step; re-running a whole stepped-sine road at h/2 ... h/10 that way
would cost minutes. This kernel is the same loop in numba: road samples interpolated by
the plant's cubic Hermite, `substeps` RK4 steps per period with the damper held, the
plant's damper modes, the controller's law, delay queue and initial command, in the same
floating-point operations and order, so at the rig's period it gives the replica's
floats (tested). The equations are quarter_car.accelerations itself, compiled.

Covers the laws with a closed form (skyhook_on_off, skyhook_continuous,
groundhook_on_off, passive) and a delay without jitter or drops; `unsupported` says
why any other set-up is not covered.

    run = simulate_compiled(setup, profile, 60.0, windows_s=[(50.0, 60.0)], period_divisor=4)
    run.window(0).t_s, run.window(0).states
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numba as nb
import numpy as np

from skyhook_analysis.numerics.dde import car_tuple
from skyhook_analysis.numerics.replica import RigSetup, road_sample_arrays
from skyhook_common.errors import ParameterError, require_positive
from skyhook_common.stamps import NS_PER_S
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller.delay_queue import DelayConfig
from skyhook_controller.laws import make_law
from skyhook_plant import quarter_car
from skyhook_plant.plant_core import PlantConfig
from skyhook_plant.road import HarmonicRoad

_acc = nb.njit(cache=True)(quarter_car.accelerations)

LAW_CODES = {'skyhook_on_off': 0, 'groundhook_on_off': 1, 'skyhook_continuous': 2, 'passive': 3}
MODE_CODES = {'force': 0, 'semi_active': 1, 'passive': 2}


@nb.njit(cache=True)
def _road(t_s, sample_ns, xs, vs):
    """RoadSampleBuffer.evaluate on samples at k * sample_ns: the interval t_a < t <= t_b."""
    req = round(t_s * 1e9)
    i = (req - 1) // sample_ns if req > 0 else 0
    ta = (i * sample_ns) * 1e-9
    dt = ((i + 1) * sample_ns) * 1e-9 - ta
    s = (t_s - ta) / dt
    xa, xb, va, vb = xs[i], xs[i + 1], vs[i], vs[i + 1]
    s2 = s * s
    s3 = s2 * s
    x = (2 * s3 - 3 * s2 + 1) * xa + (s3 - 2 * s2 + s) * dt * va + (3 * s2 - 2 * s3) * xb \
        + (s3 - s2) * dt * vb
    v = (6 * s2 - 6 * s) * (xa - xb) / dt + (3 * s2 - 4 * s + 1) * va + (3 * s2 - 2 * s) * vb
    return x, v


@nb.njit(cache=True)
def _law(code, c_min, c_max, c_law, x1, v1, x2, v2):
    """The law's coefficient (laws.py: the same comparisons and products)."""
    if code == 0:
        return c_max if v2 * (v2 - v1) >= 0.0 else c_min
    if code == 1:
        return c_max if -v1 * (v2 - v1) >= 0.0 else c_min
    if code == 2:
        vr = v2 - v1
        if v2 * vr > 0.0:
            c = c_law * v2 / vr
            return c_min if c < c_min else (c_max if c > c_max else c)
        return c_min
    return c_law


@nb.njit(cache=True)
def _run(car, sample_ns, xs, vs, period_ns, substeps, steps, mode, law, c_min, c_max, c_law,
         delay_periods, delay_command, initial_coeff, passive_coeff, state0, rec_lo, rec_hi, out):
    """Step the loop `steps` periods; states of steps rec_lo[j] <= k < rec_hi[j] go to out, in order."""
    x1, v1, x2, v2 = state0[0], state0[1], state0[2], state0[3]
    period_s = period_ns * 1e-9
    dt = period_s / substeps
    half = 0.5 * dt
    sixth = dt / 6.0
    ring_f = np.zeros(delay_periods + 1)
    ring_v = np.zeros(delay_periods + 1)
    semi_coeff = c_min
    j = 0
    row = 0
    for k in range(steps + 1):
        while j < rec_lo.size and k >= rec_hi[j]:
            j += 1
        if j < rec_lo.size and k >= rec_lo[j]:
            out[row, 0], out[row, 1], out[row, 2], out[row, 3] = x1, v1, x2, v2
            row += 1
        if k == steps:
            break
        # controller (ControllerCore.step)
        if mode == 2:
            force, coeff = 0.0, passive_coeff
        else:
            vr = v2 - v1
            c = _law(law, c_min, c_max, c_law, x1, v1, x2, v2)
            slot = k % (delay_periods + 1)
            if delay_command:
                ring_f[slot] = c * vr
                ring_v[slot] = vr
            else:
                ring_v[slot] = vr
            if delay_periods == 0:
                cmd_f, cmd_v = c * vr, vr
            elif k < delay_periods:
                cmd_f, cmd_v = initial_coeff * vr, vr
            else:
                old = (k - delay_periods) % (delay_periods + 1)
                if delay_command:
                    cmd_f, cmd_v = ring_f[old], ring_v[old]
                else:
                    cmd_f, cmd_v = c * ring_v[old], ring_v[old]
            # plant (PlantCore.damper_hold)
            if mode == 0:
                force, coeff = cmd_f, 0.0
            else:
                if cmd_v != 0.0:
                    q = cmd_f / cmd_v
                    semi_coeff = min(max(q, c_min), c_max)
                force, coeff = 0.0, semi_coeff
        # plant (PlantCore.step: quarter_car.rk4_period)
        t0_s = (k * period_ns) * 1e-9
        r_start = _road(t0_s, sample_ns, xs, vs)
        for i in range(substeps):
            ts = t0_s + i * dt
            r_mid = _road(ts + half, sample_ns, xs, vs)
            r_end = _road(t0_s + (i + 1) * dt, sample_ns, xs, vs)
            a1, a2 = _acc(car, x1, v1, x2, v2, r_start[0], r_start[1], force + coeff * (v2 - v1))
            k1x1, k1v1, k1x2, k1v2 = v1, a1, v2, a2
            y1, w1, y2, w2 = x1 + half * k1x1, v1 + half * k1v1, x2 + half * k1x2, v2 + half * k1v2
            a1, a2 = _acc(car, y1, w1, y2, w2, r_mid[0], r_mid[1], force + coeff * (w2 - w1))
            k2x1, k2v1, k2x2, k2v2 = w1, a1, w2, a2
            y1, w1, y2, w2 = x1 + half * k2x1, v1 + half * k2v1, x2 + half * k2x2, v2 + half * k2v2
            a1, a2 = _acc(car, y1, w1, y2, w2, r_mid[0], r_mid[1], force + coeff * (w2 - w1))
            k3x1, k3v1, k3x2, k3v2 = w1, a1, w2, a2
            y1, w1, y2, w2 = x1 + dt * k3x1, v1 + dt * k3v1, x2 + dt * k3x2, v2 + dt * k3v2
            a1, a2 = _acc(car, y1, w1, y2, w2, r_end[0], r_end[1], force + coeff * (w2 - w1))
            x1 = x1 + sixth * (k1x1 + 2.0 * (k2x1 + k3x1) + w1)
            v1 = v1 + sixth * (k1v1 + 2.0 * (k2v1 + k3v1) + a1)
            x2 = x2 + sixth * (k1x2 + 2.0 * (k2x2 + k3x2) + w2)
            v2 = v2 + sixth * (k1v2 + 2.0 * (k2v2 + k3v2) + a2)
            r_start = r_end
    return row


@dataclass(frozen=True)
class Window:
    """States recorded over one window: t_s (n,), states (n, 4) = (x1, x1', x2, x2')."""

    t_s: np.ndarray
    states: np.ndarray


@dataclass(frozen=True)
class CompiledRun:
    """One compiled run: its control period and the recorded windows."""

    period_s: float
    windows: tuple

    def window(self, i: int) -> Window:
        return self.windows[i]


def unsupported(setup: RigSetup) -> str | None:
    """Why the compiled loop cannot run this set-up, or None if it can."""
    if setup.plant.damper_mode == 'passive':
        return None
    if setup.law.name not in LAW_CODES:
        return f"law '{setup.law.name}' has no compiled form (compiled: {', '.join(LAW_CODES)})"
    if setup.delay.jitter_periods or setup.delay.drop_probability:
        return 'delay jitter and drops are not compiled'
    if setup.compensation is not None and setup.compensation.enabled:
        return 'delay compensation is not compiled'
    if setup.delay.applies_to == 'relative_velocity' and setup.law.output != 'coefficient':
        return 'the paper delay model needs a coefficient law'
    return None


def simulate_compiled(setup: RigSetup, profile, duration_s: float, windows_s, period_divisor: int = 1,
                      initial_state=(0.0, 0.0, 0.0, 0.0), road_sample_period_s: float | None = None) -> CompiledRun:
    """The replica's run with the control period divided by period_divisor, states kept in windows.

    The road node is unchanged (the same samples at road_sample_period_s, default the
    rig's period h); plant and controller run at h / period_divisor with the same tau in
    seconds (delay_periods scaled with it) and the same substeps per period.

    Args:
        setup: the rig (replica.setup_from_parameters).
        profile: the road profile (skyhook_plant.road).
        duration_s: sim time, s.
        windows_s: [(start_s, end_s)] where states are kept (sorted, not overlapping).
        period_divisor: whole number >= 1.
        initial_state: (x1, x1', x2, x2') at t = 0.
        road_sample_period_s: the road node's sample period, s.
    Raises:
        ParameterError: an unsupported set-up, a period that is not whole nanoseconds, a
            road that ends early, or bad windows.
    """
    reason = unsupported(setup)
    if reason:
        if setup.compensation is not None and setup.compensation.enabled:
            raise ParameterError('compensation', setup.compensation.kind, f'cannot run compiled: {reason}')
        raise ParameterError('law', setup.law.name if setup.law else None, f'cannot run compiled: {reason}')
    if isinstance(period_divisor, bool) or int(period_divisor) != period_divisor or period_divisor < 1:
        raise ParameterError('period_divisor', period_divisor, 'must be a whole number >= 1')
    base_ns = setup.plant.period_ns
    if base_ns % int(period_divisor):
        raise ParameterError('period_divisor', period_divisor, f'must divide the period ({base_ns} ns) into whole ns')
    period_ns = base_ns // int(period_divisor)
    steps = round(require_positive('duration_s', duration_s) * NS_PER_S / period_ns)
    sample_ns = base_ns if road_sample_period_s is None else round(road_sample_period_s * NS_PER_S)
    stamps, xs, vs = road_sample_arrays(profile, steps * period_ns + sample_ns - 1, sample_ns)
    if stamps[-1] < steps * period_ns:
        raise ParameterError('duration_s', duration_s, f'must not exceed the road ({profile.duration_s} s)')
    bounds = np.array([[math.ceil(a * NS_PER_S / period_ns - 1e-9), math.ceil(b * NS_PER_S / period_ns - 1e-9)]
                       for a, b in windows_s], dtype=np.int64).reshape(-1, 2)
    bounds = np.clip(bounds, 0, steps + 1)
    if np.any(bounds[:, 1] < bounds[:, 0]) or np.any(bounds[1:, 0] < bounds[:-1, 1]):
        raise ParameterError('windows_s', list(windows_s), 'must be sorted, increasing and not overlapping')
    out = np.empty((int(np.sum(bounds[:, 1] - bounds[:, 0])), 4))

    vehicle, plant = setup.vehicle, setup.plant
    mode = MODE_CODES[plant.damper_mode]
    law_code, c_law, delay_periods, delay_command, initial = 3, 0.0, 0, False, 0.0
    if mode != 2:
        law = setup.law
        law_code = LAW_CODES[law.name]
        c_law = {0: 0.0, 1: 0.0, 2: getattr(law, 'c_sky', 0.0), 3: getattr(law, 'coefficient', 0.0)}[law_code]
        tau_periods = setup.delay.effective_tau_ns / period_ns
        delay_periods = int(round(tau_periods))
        delay_command = setup.delay.applies_to == 'command'
        initial = {'c_min': vehicle.c_min, 'c_max': vehicle.c_max, 'zero': 0.0}[setup.delay.initial_command]
    rows = _run(car_tuple(vehicle), sample_ns, np.asarray(xs, dtype=float), np.asarray(vs, dtype=float),
                period_ns, plant.substeps, steps, mode, law_code, vehicle.c_min, vehicle.c_max, c_law,
                delay_periods, delay_command, initial, vehicle.damping_from_ratio(plant.passive_zeta),
                np.asarray(initial_state, dtype=float), bounds[:, 0].copy(), bounds[:, 1].copy(), out)
    assert rows == out.shape[0]
    windows, row = [], 0
    for lo, hi in bounds:
        n = int(hi - lo)
        windows.append(Window(t_s=np.arange(lo, hi, dtype=np.int64) * period_ns * 1e-9, states=out[row:row + n]))
        row += n
    return CompiledRun(period_s=period_ns * 1e-9, windows=tuple(windows))


def precompile() -> None:
    """Compile the kernel, or load it from numba's cache, on a tiny case."""
    vehicle = QuarterCarParams()
    setup = RigSetup(vehicle, PlantConfig(), make_law('skyhook_on_off', vehicle), DelayConfig())
    simulate_compiled(setup, HarmonicRoad(freq_hz=2.0), 0.05, [(0.0, 0.05)])
