"""Control laws against hand-computed cases."""

import math

import numpy as np
import pytest

from skyhook_common.errors import ParameterError
from skyhook_common.vehicle import QuarterCarParams
from skyhook_controller import laws
from skyhook_controller.laws import Law, law_class, make_law, register_law, skyhook_on_off_coefficient

PAPER = QuarterCarParams()
# c = 2 zeta m2 sqrt(k2/m2) = 2 zeta sqrt(k2 m2) = 2 zeta sqrt(3.84e6) = 2 zeta * 1959.5918...
SQRT_K2_M2 = math.sqrt(16_000.0 * 240.0)
C_MIN = 2 * 0.001 * SQRT_K2_M2
C_MAX = 2 * 0.15 * SQRT_K2_M2


def test_paper_coefficients_by_hand():
    assert PAPER.c_min == pytest.approx(C_MIN, rel=1e-15)
    assert PAPER.c_max == pytest.approx(C_MAX, rel=1e-15)
    assert C_MAX == pytest.approx(587.877538, rel=1e-9)


@pytest.mark.parametrize('v1, v2, expected', [
    (0.0, 0.2, 'max'),     # x2' vr = 0.04 > 0
    (0.3, 0.2, 'min'),     # 0.2 * -0.1 < 0
    (-0.5, -0.2, 'min'),   # -0.2 * 0.3 < 0
    (0.1, -0.2, 'max'),    # -0.2 * -0.3 > 0
    (0.4, 0.0, 'max'),     # x2' = 0: product 0, >= holds
    (0.2, 0.2, 'max'),     # vr = 0: product 0
])
def test_on_off_skyhook_is_eq_2(v1, v2, expected):
    c = PAPER.c_max if expected == 'max' else PAPER.c_min
    law = make_law('skyhook_on_off', PAPER)
    assert law.command(0, 0.0, v1, 0.0, v2) == c
    assert skyhook_on_off_coefficient(v2, v2 - v1, PAPER.c_min, PAPER.c_max) == c


def test_scalar_and_vectorized_skyhook_agree():
    rng = np.random.default_rng(3)
    v1, v2 = rng.normal(size=(2, 500))
    v2[:20] = 0.0
    v1[20:40] = v2[20:40]
    law = make_law('skyhook_on_off', PAPER)
    scalar = [law.command(0, 0.0, a, 0.0, b) for a, b in zip(v1, v2)]
    np.testing.assert_array_equal(scalar, skyhook_on_off_coefficient(v2, v2 - v1, PAPER.c_min, PAPER.c_max))


def test_passive_law():
    law = make_law('passive', PAPER, passive_zeta=0.3)
    assert law.command(0, 1.0, 2.0, 3.0, -4.0) == pytest.approx(2 * 0.3 * SQRT_K2_M2, rel=1e-15)
    assert make_law('passive', PAPER).command(0, 0, 0, 0, 0) == PAPER.c_max  # default 0.15


def test_continuous_skyhook_by_hand():
    law = make_law('skyhook_continuous', PAPER, sky_zeta=0.05)
    c_sky = 2 * 0.05 * SQRT_K2_M2                                # 195.96
    # x2' = 0.1, x1' = -0.1: vr = 0.2, c = c_sky * 0.1 / 0.2 = c_sky / 2 (inside the range)
    assert law.command(0, 0.0, -0.1, 0.0, 0.1) == pytest.approx(c_sky / 2, rel=1e-14)
    # x2' = 0.1, x1' = 0.09: vr = 0.01, c = 10 c_sky > c_max: clipped
    assert law.command(0, 0.0, 0.09, 0.0, 0.1) == PAPER.c_max
    # x2' = 0.001, x1' = -1: vr ~ 1, c ~ 0.196 < c_min = 3.9: clipped to c_min
    assert law.command(0, 0.0, -1.0, 0.0, 0.001) == PAPER.c_min
    # x2' vr < 0 and vr = 0: c_min
    assert law.command(0, 0.0, 0.2, 0.0, 0.1) == PAPER.c_min
    assert law.command(0, 0.0, 0.1, 0.0, 0.1) == PAPER.c_min


@pytest.mark.parametrize('v1, v2, expected', [
    (0.2, 0.0, 'max'),     # -x1' vr = -0.2 * -0.2 > 0
    (-0.2, 0.0, 'max'),    # 0.2 * 0.2 > 0
    (0.2, 0.5, 'min'),     # -0.2 * 0.3 < 0
    (-0.2, -0.5, 'min'),   # 0.2 * -0.3 < 0
    (0.0, 0.5, 'max'),     # product 0
])
def test_groundhook_on_off(v1, v2, expected):
    c = PAPER.c_max if expected == 'max' else PAPER.c_min
    assert make_law('groundhook_on_off', PAPER).command(0, 0.0, v1, 0.0, v2) == c


def test_hybrid_by_hand():
    law = make_law('hybrid', PAPER, hybrid_alpha=0.25, sky_zeta=0.1, ground_zeta=0.05)
    g_sky = 0.25 * 2 * 0.1 * SQRT_K2_M2
    g_gnd = 0.75 * 2 * 0.05 * SQRT_K2_M2
    # x2' = 0.1, x1' = -0.1, vr = 0.2: both terms act: F_d = g_sky 0.1 + g_gnd 0.1
    assert law.command(0, 0, -0.1, 0, 0.1) == pytest.approx((g_sky + g_gnd) * 0.1 / 0.2, rel=1e-14)
    # x2' = 0.3, x1' = 0.1, vr = 0.2: skyhook only (-x1' vr < 0)
    assert law.command(0, 0, 0.1, 0, 0.3) == pytest.approx(g_sky * 0.3 / 0.2, rel=1e-14)
    # x2' = -0.1, x1' = -0.3, vr = 0.2: groundhook only (x2' vr < 0): F_d = g_gnd * 0.3
    assert law.command(0, 0, -0.3, 0, -0.1) == pytest.approx(g_gnd * 0.3 / 0.2, rel=1e-14)
    assert law.command(0, 0, 0.1, 0, 0.1) == PAPER.c_min
    sky = make_law('hybrid', PAPER, hybrid_alpha=1.0, sky_zeta=0.1)
    cont = make_law('skyhook_continuous', PAPER, sky_zeta=0.1)
    for v1, v2 in [(-0.1, 0.1), (0.01, 0.3), (0.2, 0.1), (0.0, 0.0)]:
        assert sky.command(0, 0, v1, 0, v2) == pytest.approx(cont.command(0, 0, v1, 0, v2), rel=1e-14)


def test_add_uses_the_backward_difference_of_body_velocity():
    law = make_law('add', PAPER)
    h = 1_000_000
    assert law.command(0, 0, 0.0, 0, 0.10) == PAPER.c_min              # first state: estimate 0
    # x2' 0.10 -> 0.11 in 1 ms: x2'' = 10 m/s^2 > 0; vr = 0.11 - 0.05 > 0: c_max
    assert law.command(h, 0, 0.05, 0, 0.11) == PAPER.c_max
    assert law.body_acceleration_estimate(3 * h, 0.09) == pytest.approx(-10.0, rel=1e-9)
    # x2'' = (0.08 - 0.09) / 1 ms = -10 < 0 with vr > 0: c_min; with vr < 0: c_max
    assert law.command(4 * h, 0, 0.0, 0, 0.08) == PAPER.c_min
    assert law.command(5 * h, 0, 0.2, 0, 0.07) == PAPER.c_max
    law.reset()
    assert law.command(6 * h, 0, 0.2, 0, 0.5) == PAPER.c_min


def test_laws_stay_within_the_damper_range():
    rng = np.random.default_rng(7)
    for name in ('skyhook_on_off', 'skyhook_continuous', 'groundhook_on_off', 'hybrid', 'add'):
        law = make_law(name, PAPER)
        for k, (v1, v2) in enumerate(rng.normal(size=(300, 2))):
            assert PAPER.c_min <= law.command(k * 1000, 0.0, v1, 0.0, v2) <= PAPER.c_max


@pytest.mark.parametrize('name, values, bad', [
    ('passive', {'passive_zeta': -0.1}, 'passive_zeta'),
    ('hybrid', {'hybrid_alpha': 1.5}, 'hybrid_alpha'),
    ('skyhook_continuous', {'sky_zeta': float('nan')}, 'sky_zeta'),
    ('skyhook_on_off', {'sky_zeta': 0.1}, 'sky_zeta'),
])
def test_bad_law_parameters_are_named(name, values, bad):
    with pytest.raises(ParameterError) as err:
        make_law(name, PAPER, **values)
    assert err.value.name == bad


def test_unknown_law_is_named():
    with pytest.raises(ParameterError) as err:
        law_class('sky_hook')
    assert err.value.name == 'law' and 'skyhook_on_off' in str(err.value)
    with pytest.raises(ParameterError):
        law_class('no_such_module_xyz:Law')
    with pytest.raises(ParameterError):
        law_class('math:pi')


class BangBang(Law):
    """A user law defined outside the package."""

    name = 'test_bang_bang'
    parameters = {'threshold_mps': 0.0}

    def command(self, t_ns, x1, v1, x2, v2):
        return self.c_max if v2 > self.values['threshold_mps'] else self.c_min


def test_a_user_law_plugs_in_by_registry_and_by_import_path():
    cls = law_class(f'{__name__}:BangBang')
    assert cls is BangBang
    register_law(BangBang)
    assert 'test_bang_bang' in laws.law_names()
    law = make_law('test_bang_bang', PAPER, threshold_mps=0.5)
    assert law.command(0, 0, 0, 0, 0.6) == PAPER.c_max and law.command(0, 0, 0, 0, 0.4) == PAPER.c_min
    assert law.describe() == 'test_bang_bang(threshold_mps=0.5)'
