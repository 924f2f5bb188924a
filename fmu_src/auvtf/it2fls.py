"""Interval type-2 fuzzy logic system (paper Lemma 1, Sec. 4.1; docs/controller.md, "IT2-FLS").

N rules; rule i uses membership function i of every input. Each membership function is a
Gaussian of uncertain width: upper ``exp(-((x - c)/s)^2)``, lower the same with width
``kappa * s``. Firing intervals are the products over inputs; Nie-Tan type reduction gives the
normalized basis ``xi_i = (f_lo_i + f_up_i) / sum_k (f_lo_k + f_up_k)``. The estimate of an
unknown function is ``d_hat = Theta^T xi``.

Products of Gaussians are evaluated as one exponential of a summed exponent, and the common
factor ``exp(-a_min)`` (a_min = the smallest rule exponent) is divided out of numerator and
denominator. That is exact algebra, and it means the denominator is always >= 1: the basis never
underflows, so the "uniform 1/N on underflow" rule of the specification is never needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, List, Sequence, Tuple

from .signals import reduce_fields

INPUT_SETS = ("gravity", "euler")
#: Inputs of the system: [p, q, r] and two attitude components (``INPUT_SETS``).
INPUTS = 5


@dataclass(frozen=True)
class Partition:
    """Centers ``c_ij = m1_j - m2_j * i`` and widths ``m3_j`` for input j, rule i = 0..N-1."""

    def __reduce__(self) -> Tuple[Any, ...]:
        return reduce_fields(self)

    m1: Tuple[float, ...]
    m2: Tuple[float, ...]
    m3: Tuple[float, ...]


# Inputs [p, q, r, g_x, g_y] with g = R^T e3 (default, no singularity at theta = 90 deg).
GRAVITY_PARTITION = Partition(m1=(1.0, 1.0, 0.2, 1.0, 1.0), m2=(0.5, 0.5, 0.1, 0.5, 0.5),
                              m3=(0.25, 0.25, 0.05, 0.25, 0.25))
# The paper's inputs [p, q, r, phi, theta] (Euler angles: singular at theta = 90 deg).
EULER_PARTITION = Partition(m1=(1.0, 1.0, 0.2, 2.0 * math.pi, math.pi),
                            m2=(0.5, 0.5, 0.1, math.pi, math.pi / 2.0),
                            m3=(0.25, 0.25, 0.05, math.pi / 2.0, math.pi / 4.0))


class IntervalType2Fls:
    """Basis functions xi(x) of an IT2-FLS with ``rules`` rules and a given input partition."""

    def __init__(self, partition: Partition, rules: int = 5, width_ratio: float = 0.6) -> None:
        if not (0.0 < width_ratio <= 1.0):
            raise ValueError(f"invalid parameter width_ratio = {width_ratio!r}: must be in (0, 1]")
        if rules < 1:
            raise ValueError(f"invalid parameter rules = {rules!r}: must be >= 1")
        if not len(partition.m1) == len(partition.m2) == len(partition.m3) == INPUTS:
            raise ValueError(f"a partition has one (m1, m2, m3) per input: {INPUTS} inputs")
        self.rules = rules
        self.width_ratio = width_ratio
        # Per rule: tuple of (center, 1/width) per input.
        self._rules = tuple(
            tuple((m1 - m2 * i, 1.0 / m3) for m1, m2, m3 in zip(partition.m1, partition.m2, partition.m3))
            for i in range(rules)
        )
        # The same per rule as one flat 10-tuple (c0, 1/s0, ..., c4, 1/s4) for ``basis``: a
        # fixed-length tuple unpacks into native floats when compiled (auvtf.compiled).
        self._flat_rules: Tuple[Tuple[float, float, float, float, float, float, float, float, float, float], ...] = \
            tuple((r[0][0], r[0][1], r[1][0], r[1][1], r[2][0], r[2][1], r[3][0], r[3][1], r[4][0], r[4][1])
                  for r in self._rules)
        self._lower_scale = 1.0 / (width_ratio * width_ratio)

    def basis(self, x: Sequence[float]) -> Tuple[float, ...]:
        """The normalized Nie-Tan basis xi(x); sums to 1.

        Written out for the five inputs (the controller's hot path); ``firing_intervals`` is the
        direct form the tests compare it with.
        """
        x0, x1, x2, x3, x4 = x
        exponents: List[float] = []
        for c0, s0, c1, s1, c2, s2, c3, s3, c4, s4 in self._flat_rules:
            d0, d1, d2 = (x0 - c0) * s0, (x1 - c1) * s1, (x2 - c2) * s2
            d3, d4 = (x3 - c3) * s3, (x4 - c4) * s4
            exponents.append(d0 * d0 + d1 * d1 + d2 * d2 + d3 * d3 + d4 * d4)
        a_min = min(exponents)
        k = self._lower_scale
        # f_up = exp(-a), f_lo = exp(-a k); both divided by exp(-a_min).
        weights = [math.exp(a_min - a) + math.exp(a_min - a * k) for a in exponents]
        total = math.fsum(weights)
        return tuple([w / total for w in weights])

    def firing_intervals(self, x: Sequence[float]) -> Tuple[Tuple[float, float], ...]:
        """Unnormalized (lower, upper) firing strengths per rule, by direct products (for tests)."""
        out = []
        for rule in self._rules:
            up = lo = 1.0
            for xj, (c, inv_s) in zip(x, rule):
                d = (xj - c) * inv_s
                up *= math.exp(-d * d)
                lo *= math.exp(-d * d * self._lower_scale)
            out.append((lo, up))
        return tuple(out)
