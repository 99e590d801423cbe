"""Oracles for the Floquet multipliers of unstable periodic orbits: the shooting path.

Where no simulation settles onto the orbit, floquet_multipliers finds it by Newton's method
on the period map (orbit_source 'shooting'); above DENSE_MAX unknowns the Newton steps are
GMRES solves and the multipliers come from ARPACK. The oracle: a small perturbation of the
orbit, followed period by period in a plain simulation (the kernel's `advance`), grows like
the powers of the dominant multipliers; a two-term recurrence fitted to it (Prony, as in
test_independent_oracles) gives |mu| with no Jacobian or eigenvalue solver.

The orbit the oracle perturbs is one of the plain simulation: shooting keeps the switching
instants logged by the run it started from (the delayed velocity's interpolation kinks), so
its fixed point moves by up to 5e-3 (scaled) in the second period of a plain simulation. Newton
passes written here, each after one period that logs the orbit's own switchings, remove
that; the orbit is then checked to return to itself over three periods of plain simulation.
"""

import numpy as np
import pytest
import scipy.sparse.linalg

from skyhook_analysis.numerics import _dde_kernel as kernel
from skyhook_analysis.numerics import dde
from skyhook_analysis.numerics.dde import DdeOptions, floquet_multipliers
from skyhook_analysis.numerics.models import DamperLaw
from skyhook_common.vehicle import QuarterCarParams

P = QuarterCarParams()
B_M = 0.01
#: The passive start diverges or wanders at these points: give up on it early.
OPTIONS = DdeOptions(max_duration_s=20.0)


def _capture_orbits(monkeypatch):
    """Record the buffers of every orbit floquet_multipliers linearizes (the section, the fixed point)."""
    orbits = []
    largest = dde._largest_eigenvalues

    def spy(pmap, z, image, n_keep):
        car, cfg, hx, hd, k, st = pmap.args
        orbits.append((car, cfg.copy(), hx.copy(), hd.copy(), int(k), st.copy()))
        return largest(pmap, z, image, n_keep)

    monkeypatch.setattr(dde, '_largest_eigenvalues', spy)
    return orbits


def _scale(cfg, ring):
    """Scale of a map state's entries: b w for velocities, b w^2 for their derivatives, b for positions."""
    w = cfg[5]
    return np.concatenate([np.tile([w, w, w * w, w * w], ring), [1.0, 1.0]]) * B_M


def _one_period(car, cfg, run):
    hx, hd, st, k = run
    run[3] = kernel.advance(car, cfg, hx[k % hx.shape[0]].copy(), hx, hd, k, st, int(cfg[7]))
    return kernel.map_state(hx, hd, run[3])


def _orbit_of_the_simulation(car, cfg, hx, hd, k, st):
    """From a shooting orbit, the nearby periodic orbit of the plain simulation.

    Each pass runs one period (the log then holds this trajectory's switchings) and solves
    P(z) = z with that log by chord Newton (its own finite-difference Jacobian, formed once:
    nothing of the Floquet code's arithmetic), until a period with the refreshed log returns
    to its start. Returns the run and the scale.
    """
    run = [hx.copy(), hd.copy(), st.copy(), k]
    scale = _scale(cfg, hx.shape[0])
    eps = 1e-6
    jac = None
    for _ in range(10):
        z = _one_period(car, cfg, run)
        hx, hd, st, k = run
        image = kernel.period_map_images(car, cfg, hx, hd, k, st, z[None, :])[0]
        if np.max(np.abs(image - z) / scale) < 1e-11:
            return run, scale
        if jac is None:
            cols = kernel.period_map_images(car, cfg, hx, hd, k, st, z[None, :] + np.diag(eps * scale))
            jac = ((cols - image[None, :]) / scale[None, :]).T / eps - np.eye(z.size)
        for _ in range(6):
            z = z + np.linalg.solve(jac, (z - image) / scale) * scale
            kernel.set_map_state(hx, hd, k, st, z)
            image = kernel.period_map_images(car, cfg, hx, hd, k, st, z[None, :])[0]
            if np.max(np.abs(image - z) / scale) < 1e-12:
                break
    raise AssertionError('no periodic orbit of the plain simulation near the shooting orbit')


def _returns(car, cfg, run, scale, periods):
    """Largest scaled distance of the orbit's next `periods` period ends from its start."""
    copy = [a.copy() for a in run[:3]] + [run[3]]
    start = kernel.map_state(*copy[:2], copy[3])
    return max(np.max(np.abs(_one_period(car, cfg, copy) - start) / scale) for _ in range(periods))


def _growth(car, cfg, run, scale, size=1e-9, start=3, largest=1e-5):
    """|mu| from the deviation of a run with positions displaced by `size` b.

    Both runs are followed period by period; the scaled deviations e_n from period `start`
    until the first reaches `largest` (linear there: the fit moves by 1e-5 between 1e-6 and
    1e-5, by 1e-3 at 1e-3) are fitted by e_(n+2) = a e_(n+1) + b e_n. Returns the largest
    root and the periods fitted.
    """
    runs = [[a.copy() for a in run[:3]] + [run[3]] for _ in range(2)]
    hx, hd, st, k = runs[1]
    z = kernel.map_state(hx, hd, k)
    z[-2:] += size * B_M * np.array([1.0, -0.7])        # positions only: no velocity crosses a surface
    kernel.set_map_state(hx, hd, k, st, z)
    deviation = []
    while len(deviation) < 80:
        states = [_one_period(car, cfg, r) for r in runs]
        deviation.append((states[1] - states[0]) / scale)
        if np.max(np.abs(deviation[-1])) >= largest:
            break
    e = np.array(deviation[start:-1])
    assert len(e) >= 8, f'{len(e)} periods to fit'
    (a, b), *_ = np.linalg.lstsq(np.column_stack([e[1:-1].ravel(), e[:-2].ravel()]), e[2:].ravel(), rcond=None)
    return max(abs(np.roots([1.0, -a, -b]))), len(e)


def _oracle(orbit):
    """The growth factor per period about the plain simulation's orbit next to a captured shooting orbit."""
    car, cfg, hx, hd, k, st = orbit
    run, scale = _orbit_of_the_simulation(car, cfg, hx, hd, k, st)
    moved = np.max(np.abs(kernel.map_state(run[0], run[1], run[3]) - kernel.map_state(hx, hd, k)) / scale)
    assert moved < 1e-2, f'the orbit next to the shooting orbit: moved {moved:.1e}'
    assert _returns(car, cfg, run, scale, 3) < 1e-10, 'a periodic orbit of the plain simulation'
    return _growth(car, cfg, run, scale)


def test_an_unstable_shooting_orbit_grows_at_its_largest_multiplier(monkeypatch):
    """3 Hz, tau = 0.1 s: the passive start does not settle; shooting finds an orbit with a complex pair
    |mu| = 1.40392 (dense path, 414 unknowns). A perturbation of 1e-9 b of that orbit grows by the same
    factor per period in a plain simulation: measured 1.40417 (2.5e-4 apart), bound 1.5e-3.
    """
    orbits = _capture_orbits(monkeypatch)
    res = floquet_multipliers(P, DamperLaw('paper', 0.1), [3.0], B_M, OPTIONS, half_step=False)
    assert res.orbit_source[0] == 'shooting' and res.dimension[0] <= dde.DENSE_MAX
    mu = float(res.max_modulus[0])
    assert mu > 1.2, 'an unstable orbit'
    growth, fitted = _oracle(orbits[0])
    assert growth == pytest.approx(mu, abs=1.5e-3), (growth, fitted)


def test_the_arpack_and_gmres_path_gives_the_dense_multiplier_and_the_growth(monkeypatch):
    """5 Hz, tau = 0.2 s: 814 unknowns, above DENSE_MAX, so Newton's steps are GMRES solves and the
    multipliers ARPACK's, with no dense Jacobian formed. With DENSE_MAX raised, the dense path from the
    same start finds the same orbit (measured 5e-12 apart, bound 1e-8 from Newton's 1e-9 defect) and the
    same |mu| (measured 6e-7, bound 5e-6). A perturbation of the orbit grows by |mu| per period in a plain
    simulation: measured 1.26006 against 1.25732, bound 5e-3. That gap is Floquet's, first order in h:
    its map state leaves out the logged switching instants (1.6e-3 at h/2, 6.8e-4 at h/4; the growth
    stays 1.26006).
    """
    calls = {'eigs': 0, 'gmres': 0, 'dense': 0}

    def counted(name, function):
        def wrapper(*args, **kwargs):
            calls[name] += 1
            return function(*args, **kwargs)
        return wrapper

    monkeypatch.setattr(scipy.sparse.linalg, 'eigs', counted('eigs', scipy.sparse.linalg.eigs))
    monkeypatch.setattr(scipy.sparse.linalg, 'gmres', counted('gmres', scipy.sparse.linalg.gmres))
    monkeypatch.setattr(dde._PeriodMap, 'dense_jacobian', counted('dense', dde._PeriodMap.dense_jacobian))
    orbits = _capture_orbits(monkeypatch)
    law = DamperLaw('paper', 0.2)
    res = floquet_multipliers(P, law, [5.0], B_M, OPTIONS, half_step=False)
    assert res.orbit_source[0] == 'shooting' and res.dimension[0] > dde.DENSE_MAX
    assert calls['eigs'] == 1 and calls['gmres'] >= 1 and calls['dense'] == 0, calls
    mu = float(res.max_modulus[0])
    assert mu > 1.1, 'an unstable orbit'

    monkeypatch.setattr(dde, 'DENSE_MAX', 10 ** 6)
    dense = floquet_multipliers(P, law, [5.0], B_M, OPTIONS, half_step=False)
    assert dense.orbit_source[0] == 'shooting' and calls['dense'] >= 2 and calls['eigs'] == 1, calls
    scale = _scale(orbits[0][1], orbits[0][2].shape[0])
    arpack_z, dense_z = (kernel.map_state(hx, hd, k) / scale for _, _, hx, hd, k, _ in orbits)
    assert np.max(np.abs(arpack_z - dense_z)) < 1e-8, 'the same orbit'
    assert float(dense.max_modulus[0]) == pytest.approx(mu, abs=5e-6)

    growth, fitted = _oracle(orbits[0])
    assert growth == pytest.approx(mu, abs=5e-3), (growth, fitted)
