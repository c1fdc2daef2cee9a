"""Function gains of Table 1: formula values, monotonicity, G(0) = k0, the cap."""
import math

import numpy as np
import pytest

from gvac.law.gains import FunctionGain, gain_base
from gvac.law.params import GAIN_TYPES, GainParams

LAM = 3.0
PI_ = 0.7
P1, P2, K0 = 2.5, 1.7, 0.4
POINTS = (0.0, 0.05, 0.3, 1.0, 2.2, 5.0)

FORMULAS = {
    "I": lambda a: a,
    "II": lambda a: math.tanh(a),
    "III": lambda a: LAM ** a - 1.0,
    "IV": lambda a: math.log(a + 1.0) / math.log(LAM),
    "V": lambda a: 1.0 / (1.0 + LAM ** (-a)) - 0.5,
    "VI": lambda a: abs(1.0 / (PI_ + a) - 1.0 / PI_),
}


@pytest.mark.parametrize("kind", GAIN_TYPES)
@pytest.mark.parametrize("rho", POINTS + tuple(-p for p in POINTS[1:]))
def test_gain_equals_its_formula(kind, rho):
    g = FunctionGain(GainParams(type=kind, p1=P1, p2=P2, k0=K0, lam=LAM, Pi=PI_))
    expected = K0 + P1 * FORMULAS[kind](abs(rho)) ** P2
    assert g(rho) == pytest.approx(expected, rel=1e-12, abs=1e-15)


@pytest.mark.parametrize("kind", GAIN_TYPES)
@pytest.mark.parametrize("p2", (0.5, 1.0, 2.0, 3.0))
def test_gain_is_monotone_increasing_on_the_half_line(kind, p2):
    g = FunctionGain(GainParams(type=kind, p1=P1, p2=p2, k0=K0, lam=LAM, Pi=PI_))
    a = np.linspace(0.0, 20.0, 4001)
    values = np.array([g(x) for x in a])
    assert np.all(np.diff(values) >= 0.0)
    assert values[-1] > values[0]


@pytest.mark.parametrize("kind", GAIN_TYPES)
def test_gain_at_zero_is_the_static_floor(kind):
    assert FunctionGain(GainParams(type=kind, p1=P1, p2=P2, k0=K0, lam=LAM, Pi=PI_))(0.0) == K0
    assert FunctionGain(GainParams(type=kind, p1=P1, p2=P2, k0=0.0, lam=LAM, Pi=PI_))(0.0) == 0.0


@pytest.mark.parametrize("kind", GAIN_TYPES)
def test_gain_is_capped_and_never_overflows(kind):
    g = FunctionGain(GainParams(type=kind, p1=1e6, p2=3.0, k0=1.0, lam=LAM, Pi=PI_, gmax=20.0))
    for a in (10.0, 1e3, 1e6):
        assert g(a) <= 20.0
    assert FunctionGain(GainParams(type="III", p1=1.0, p2=2.0, lam=10.0))(1e4) == math.inf


def test_static_gain_p1_zero_is_constant():
    g = FunctionGain(GainParams(type="III", p1=0.0, k0=7.0))
    assert all(g(a) == 7.0 for a in POINTS)


def test_unknown_gain_type_is_rejected():
    with pytest.raises(ValueError, match="type must be one of"):
        GainParams(type="VII")
    with pytest.raises(ValueError, match="unknown gain type"):
        gain_base("VII", 1.0)
