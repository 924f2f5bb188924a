"""The IT2-FLS's construction and direct firing strengths against the specification's formulas
(docs/controller.md, "IT2-FLS"): gaps the mutation run found (benchmarks/mutation.py)."""

import math

import numpy as np
import pytest

from auvtf.it2fls import GRAVITY_PARTITION, INPUTS, IntervalType2Fls, Partition


def test_defaults_are_five_rules_and_width_ratio_0_6():
    fls = IntervalType2Fls(GRAVITY_PARTITION)
    assert (fls.rules, fls.width_ratio) == (5, 0.6)
    assert len(fls.basis((0.1, -0.2, 0.05, 0.3, -0.4))) == 5


def test_rule_count_and_width_ratio_bounds():
    assert len(IntervalType2Fls(GRAVITY_PARTITION, rules=1).basis((0.0,) * INPUTS)) == 1
    with pytest.raises(ValueError, match=r"^invalid parameter rules = 0: must be >= 1$"):
        IntervalType2Fls(GRAVITY_PARTITION, rules=0)
    assert IntervalType2Fls(GRAVITY_PARTITION, width_ratio=1.0).width_ratio == 1.0
    for bad in (0.0, 1.5, -0.1):
        with pytest.raises(ValueError, match=r"^invalid parameter width_ratio = .*: must be in \(0, 1\]$"):
            IntervalType2Fls(GRAVITY_PARTITION, width_ratio=bad)
    short = Partition(m1=(1.0,) * 4, m2=(0.5,) * 4, m3=(0.1,) * 4)
    with pytest.raises(ValueError, match=r"^a partition has one \(m1, m2, m3\) per input: 5 inputs$"):
        IntervalType2Fls(short)


def test_firing_intervals_are_the_products_of_the_gaussians():
    """Upper: prod exp(-((x - c)/s)^2); lower: the same with width kappa s; c = m1 - m2 i, s = m3."""
    m1, m2, m3 = (np.array(v) for v in (GRAVITY_PARTITION.m1, GRAVITY_PARTITION.m2, GRAVITY_PARTITION.m3))
    rng = np.random.default_rng(5)
    for kappa in (0.6, 0.9):
        fls = IntervalType2Fls(GRAVITY_PARTITION, rules=4, width_ratio=kappa)
        for _ in range(10):
            x = rng.uniform(-1.0, 1.0, INPUTS)
            got = fls.firing_intervals(tuple(x))
            for i, (lo, up) in enumerate(got):
                c = m1 - m2 * i
                assert up == pytest.approx(math.exp(-np.sum(((x - c) / m3) ** 2)), rel=1e-12)
                assert lo == pytest.approx(math.exp(-np.sum(((x - c) / (kappa * m3)) ** 2)), rel=1e-12)
