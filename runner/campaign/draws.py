"""The distributions a campaign draws its parameters from, checked strictly, sampled reproducibly.

A ``[draw.<group>]`` entry is an inline table naming its distribution and that distribution's
keys (all numbers finite)::

    uniform     low, high            low < high; U[low, high)
    normal      mean, std            std > 0
    loguniform  low, high            0 < low < high; exp(U[ln low, ln high))
    choice      values [, weights]   one of ``values`` (numbers, strings or booleans, one type),
                                     with probabilities proportional to ``weights`` (>= 0) if given
    cone        max_deg              only ``initial.attitude``: a rotation by an angle of at most
                                     max_deg (0 < max_deg <= 180) about a random axis, uniform
                                     over that ball of rotations (Haar measure)

Sampling uses one ``numpy.random.Generator`` per run (seeded with the run's own seed), drawing
the parameters in sorted name order, so a run's values follow from its seed alone.
"""

from __future__ import annotations

import difflib
import math
from dataclasses import dataclass
from typing import Any, Mapping, Tuple

import numpy as np

from ..common.errors import UsageError

#: distribution -> (required keys, optional keys)
KEYS = {
    "uniform": (("low", "high"), ()),
    "normal": (("mean", "std"), ()),
    "loguniform": (("low", "high"), ()),
    "choice": (("values",), ("weights",)),
    "cone": (("max_deg",), ()),
}
DISTRIBUTIONS = tuple(KEYS)


@dataclass(frozen=True)
class Distribution:
    """One parameter's distribution (``kind`` of DISTRIBUTIONS) and its arguments."""

    kind: str
    args: Tuple[Tuple[str, Any], ...]

    def arg(self, name: str) -> Any:
        return dict(self.args)[name]

    def sample(self, rng: np.random.Generator) -> Any:
        """One draw (a rotation vector in rad for ``cone``)."""
        if self.kind == "uniform":
            return float(rng.uniform(self.arg("low"), self.arg("high")))
        if self.kind == "normal":
            return float(rng.normal(self.arg("mean"), self.arg("std")))
        if self.kind == "loguniform":
            return float(math.exp(rng.uniform(math.log(self.arg("low")), math.log(self.arg("high")))))
        if self.kind == "choice":
            values = self.arg("values")
            weights = dict(self.args).get("weights")
            p = None if weights is None else np.asarray(weights, dtype=float) / float(sum(weights))
            return values[int(rng.choice(len(values), p=p))]
        return cone_sample(rng, math.radians(self.arg("max_deg")))

    def describe(self) -> str:
        """``uniform(low=0.5, high=2)``."""
        return f"{self.kind}({', '.join(f'{k}={v!r}' for k, v in self.args)})"


def cone_sample(rng: np.random.Generator, max_angle: float) -> Tuple[float, float, float]:
    """A rotation vector (rad) uniform over the rotations of angle <= ``max_angle``.

    The axis is uniform on the sphere (a normalized Gaussian vector); the angle has the Haar
    density (1 - cos t) / (max - sin max) on [0, max], drawn by inverting its distribution
    function F(t) = (t - sin t) / (max - sin max) with bisection (monotone, 60 halvings).
    """
    v = rng.normal(size=3)
    axis = v / float(np.linalg.norm(v))
    u = float(rng.uniform()) * (max_angle - math.sin(max_angle))
    lo, hi = 0.0, max_angle
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if mid - math.sin(mid) < u:
            lo = mid
        else:
            hi = mid
    angle = 0.5 * (lo + hi)
    return (float(axis[0] * angle), float(axis[1] * angle), float(axis[2] * angle))


def _number(table: Mapping[str, Any], key: str, where: str) -> float:
    value = table[key]
    if type(value) not in (int, float) or not math.isfinite(value):
        raise UsageError(f"{where}: key {key!r}: expected a finite number, got {value!r}")
    return float(value)


def _choice_args(table: Mapping[str, Any], where: str) -> Tuple[Tuple[str, Any], ...]:
    values = table["values"]
    if type(values) is not list or not values:
        raise UsageError(f"{where}: key 'values': expected a non-empty array, got {values!r}")
    kinds = {float if type(v) is int else type(v) for v in values}
    if len(kinds) != 1 or not kinds <= {float, str, bool}:
        raise UsageError(f"{where}: key 'values': expected numbers, strings or booleans of one type, "
                         f"got {values!r}")
    args: Tuple[Tuple[str, Any], ...] = (("values", tuple(values)),)
    if "weights" in table:
        w = table["weights"]
        if (type(w) is not list or len(w) != len(values)
                or any(type(x) not in (int, float) or not math.isfinite(x) or x < 0 for x in w) or sum(w) <= 0):
            raise UsageError(f"{where}: key 'weights': expected {len(values)} numbers >= 0 with a "
                             f"positive sum, got {w!r}")
        args += (("weights", tuple(float(x) for x in w)),)
    return args


def parse(table: Any, where: str) -> Distribution:
    """The distribution of one ``[draw]`` entry; every mistake is a one-line UsageError."""
    if type(table) is not dict:
        raise UsageError(f"{where}: expected an inline table such as "
                         f"{{ distribution = \"uniform\", low = 0.8, high = 1.2 }}, got {table!r}")
    kind = table.get("distribution")
    if kind not in KEYS:
        close = difflib.get_close_matches(str(kind), DISTRIBUTIONS, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UsageError(f"{where}: unknown distribution {kind!r}{hint} "
                         f"(distributions: {', '.join(DISTRIBUTIONS)})")
    required, optional = KEYS[kind]
    for key in table:
        if key != "distribution" and key not in required + optional:
            raise UsageError(f"{where}: unknown key {key!r} for a {kind} distribution "
                             f"(keys: {', '.join(required + optional)})")
    for key in required:
        if key not in table:
            raise UsageError(f"{where}: a {kind} distribution needs the key {key!r}")
    if kind == "choice":
        return Distribution(kind, _choice_args(table, where))
    args = tuple((k, _number(table, k, where)) for k in required)
    d = dict(args)
    if kind in ("uniform", "loguniform") and not d["low"] < d["high"]:
        raise UsageError(f"{where}: {kind} needs low < high, got low = {d['low']!r}, high = {d['high']!r}")
    if kind == "loguniform" and d["low"] <= 0:
        raise UsageError(f"{where}: loguniform needs low > 0, got {d['low']!r}")
    if kind == "normal" and not d["std"] > 0:
        raise UsageError(f"{where}: normal needs std > 0, got {d['std']!r}")
    if kind == "cone" and not 0 < d["max_deg"] <= 180:
        raise UsageError(f"{where}: cone needs 0 < max_deg <= 180, got {d['max_deg']!r}")
    return Distribution(kind, args)
