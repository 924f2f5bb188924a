"""IT2-FLS basis: Nie-Tan type reduction against a direct product evaluation."""

import math

import numpy as np
import pytest

from auvtf.it2fls import EULER_PARTITION, GRAVITY_PARTITION, IntervalType2Fls

RNG = np.random.default_rng(3)


@pytest.mark.parametrize("partition", [GRAVITY_PARTITION, EULER_PARTITION])
def test_basis_matches_direct_nie_tan(partition):
    fls = IntervalType2Fls(partition, 5, 0.6)
    # Inputs within a few widths of the centres, where the direct products do not underflow.
    for x in RNG.normal(size=(50, 5)) * np.array(partition.m3) * 2.0 + np.array(partition.m1) - 2 * np.array(partition.m2):
        fired = fls.firing_intervals(x)
        total = sum(lo + up for lo, up in fired)
        direct = [(lo + up) / total for lo, up in fired]
        assert np.allclose(fls.basis(x), direct, rtol=1e-12, atol=1e-300)
        assert math.fsum(fls.basis(x)) == pytest.approx(1.0, abs=1e-15)


def test_lower_membership_is_narrower_and_equal_at_ratio_one():
    x = (0.1, 0.3, -0.05, 0.2, 0.9)
    for lo, up in IntervalType2Fls(GRAVITY_PARTITION, 5, 0.6).firing_intervals(x):
        assert 0.0 <= lo <= up <= 1.0
    for lo, up in IntervalType2Fls(GRAVITY_PARTITION, 5, 1.0).firing_intervals(x):
        assert lo == up


def test_rule_centres_follow_m1_minus_m2_i():
    fls = IntervalType2Fls(GRAVITY_PARTITION, 5, 0.6)
    for i in range(5):
        centre = [m1 - m2 * i for m1, m2 in zip(GRAVITY_PARTITION.m1, GRAVITY_PARTITION.m2)]
        xi = fls.basis(centre)
        assert int(np.argmax(xi)) == i


def test_far_inputs_do_not_underflow():
    fls = IntervalType2Fls(GRAVITY_PARTITION, 5, 0.6)
    xi = fls.basis((40.0, -40.0, 30.0, 50.0, -50.0))     # every product underflows to 0.0
    assert all(math.isfinite(v) for v in xi)
    assert math.fsum(xi) == pytest.approx(1.0)
    # The limit is the rule with the smallest exponent, as the exact algebra says.
    assert max(xi) > 0.99


def test_bad_width_ratio_rejected():
    with pytest.raises(ValueError, match="width_ratio"):
        IntervalType2Fls(GRAVITY_PARTITION, 5, 0.0)
