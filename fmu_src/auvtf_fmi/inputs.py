"""Input policies of the FMUs that go beyond "finite" (docs/fmu-inputs.md has the full table).

The rotation-matrix input of the controllers (``R11 .. R33``):

- accepted unchanged if ``|R^T R - I|_F <= ROTATION_EXACT`` (1e-12) and det R > 0. A plant that
  keeps its attitude as a unit quaternion delivers ~1e-15, so a normal run is never altered;
- re-projected to the nearest rotation (the orthogonal polar factor, nearest in the Frobenius
  norm) if ``ROTATION_EXACT < |R^T R - I|_F <= ROTATION_REPAIRABLE`` (1e-3, about 0.03 deg of
  distortion: float32 round-off or a drifting direction-cosine integrator) and det R > 0;
- rejected otherwise (a reflection, a singular matrix, or too far from any rotation to guess
  what was meant): :class:`RejectedInput`, which the glue turns into fmi2Discard with the message.
"""

from __future__ import annotations

from typing import Tuple

from auvtf import so3
from auvtf.so3 import Mat3

from .base import fmt_value

#: At or below this orthonormality error a rotation input passes bit for bit.
ROTATION_EXACT = 1e-12
#: Up to this orthonormality error a rotation input is re-projected; above it, rejected.
ROTATION_REPAIRABLE = 1e-3
_NEWTON_SCHULZ_MAX = 8


class RejectedInput(ValueError):
    """An input the FMU refuses; the message names the variables and their values."""


def nearest_rotation(m: Mat3) -> Mat3:
    """The orthogonal polar factor of m by the Newton-Schulz iteration X <- X (3 I - X^T X) / 2.

    Converges quadratically for |m^T m - I| < 1 (here at most 1e-3: 3 or 4 iterations to
    round-off); the result keeps det > 0 and is the rotation nearest to m in the Frobenius norm.
    """
    x = m
    err = so3.orthonormality_error(x)
    for _ in range(_NEWTON_SCHULZ_MAX):
        p = so3.matmul_tn(x, x)
        q = tuple(tuple((1.5 if i == j else 0.0) - 0.5 * p[i][j] for j in range(3)) for i in range(3))
        y = so3.matmul(x, q)  # type: ignore[arg-type]
        new = so3.orthonormality_error(y)
        if not new < err:
            break
        x, err = y, new
    return x


def rotation_input(m: Mat3) -> Tuple[Mat3, float]:
    """(rotation to use, orthonormality error of m); RejectedInput if m is not usable.

    The returned error is 0.0 when m passes unchanged, so callers can count repairs cheaply.
    """
    err = so3.orthonormality_error(m)
    det = so3.det3(m)
    if err <= ROTATION_EXACT and det > 0.0:
        return m, 0.0
    if err <= ROTATION_REPAIRABLE and det > 0.0:
        return nearest_rotation(m), err
    rows = ", ".join("[" + ", ".join(fmt_value(float(x)) for x in row) + "]" for row in m)
    why = "det R <= 0 (a reflection or singular)" if err <= ROTATION_REPAIRABLE else \
        f"|R^T R - I| = {err:.3g} > {ROTATION_REPAIRABLE:g} (the largest error that is re-projected)"
    raise RejectedInput(f"inputs R11..R33 = [{rows}] are not a rotation matrix: {why}, det R = {det:.6g}")
