"""Every parameter's declared admissible range (``auvtf.signals.param``: bounds, choices) is what
its dataclass's ``validate()`` enforces, so ``python -m runner info`` and the scenario template
(which print the declarations) cannot drift from the checks.

For each documented field of the plant's and every controller's parameters, the others at their
defaults: a finite bound is rejected at it (open) or just beyond it (closed), naming the
parameter, and accepted at it (closed); every choice is accepted, another text rejected; a value
well inside is accepted (ten times the default where there is no upper bound); a field with no
declaration accepts -1000 and 1000 (integers: -5 and 5).
"""
from __future__ import annotations

import math

import pytest

from auvtf.plant import PlantParams
from auvtf.registry import CONTROLLERS
from auvtf.signals import Bounds, admissible, parameter_fields

TYPES = [PlantParams] + [spec.params for spec in CONTROLLERS.values()]
CASES = [(t, f) for t in TYPES for f in parameter_fields(t)]


def _check(ptype: type, name: str, value):
    """None if ``validate()`` accepts ``value`` for ``name``, else the message."""
    try:
        ptype(**{name: value}).validate()
    except ValueError as exc:
        return str(exc)
    return None


def _beyond(bound: float, outward: float, integer: bool):
    return bound + outward if integer else math.nextafter(bound, outward * math.inf)


@pytest.mark.parametrize("ptype, f", CASES, ids=[f"{t.__name__}.{f.name}" for t, f in CASES])
def test_declared_range_is_what_validate_enforces(ptype, f):
    bounds, choices = f.metadata["bounds"], f.metadata["choices"]
    integer = isinstance(f.default, int)
    assert _check(ptype, f.name, f.default) is None
    if choices:
        assert f.default in choices
        for c in choices:
            assert _check(ptype, f.name, c) is None, c
        assert f.name in (_check(ptype, f.name, "no-such-choice") or ""), "another text is rejected"
        return
    if bounds is None:
        for value in ((-5, 5) if integer else (-1000.0, 1000.0)):
            assert _check(ptype, f.name, value) is None, (value, "declared as any value")
        return
    assert isinstance(bounds, Bounds)
    for bound, is_open, outward in ((bounds.low, bounds.low_open, -1.0), (bounds.high, bounds.high_open, 1.0)):
        if math.isinf(bound):
            continue
        out = bound if is_open else _beyond(bound, outward, integer)
        msg = _check(ptype, f.name, int(out) if integer else out)
        assert msg is not None and f.name in msg, (out, msg)
        if not is_open:
            assert _check(ptype, f.name, int(bound) if integer else bound) is None, (bound, "closed bound")
    if math.isinf(bounds.high):
        inside = 10 * f.default if f.default else (10 if integer else 10.0)
        assert _check(ptype, f.name, inside) is None, inside


def test_admissible_text():
    fields = {f.name: f for f in parameter_fields(CONTROLLERS["proposed"].params)}
    assert admissible(fields["eps"]) == "(0, 2 pi)"
    assert admissible(fields["substeps"]) == "[1, 1000]"
    assert admissible(fields["width_ratio"]) == "(0, 1]"
    assert admissible(fields["B"]) == "[0, inf); k3 A1 > B^2"
    assert admissible(fields["eps_sign"]) == "rule | positive | negative"
    assert admissible(fields["fls_seed"]) == "any integer"
    assert admissible(fields["alpha0"]) == "any finite value"
