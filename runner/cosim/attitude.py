"""The plant's attitude error of a run and the bound it must stay within (the acceptance bound).

Attitude error: ``e = |err|`` with ``err = vee(log(R_d^T R))``, R the *plant's* attitude (its
quaternion outputs) and ``R_d = Rz(psi_d) Ry(theta_d)`` from the runner's setpoint columns. Not
the controller's ``err_*`` outputs: with its delay predictor on, a controller's outputs describe
the state it predicts, not the one the plant is in.

Acceptance bound: after its transients a run's error stays below ``2 abs(eps) + 0.15`` rad.

Here, in the co-simulation layer, because fault recovery (``runner.cosim.faults``) is judged by
them; the study's metrics (``runner.study.metrics``) use the same functions. Every function takes
the columns of one result (``time``, ``plant.*``, ``controller.*``, ``runner.*``, a mapping of
name -> array) and is pure.
"""

from __future__ import annotations

import math
from typing import Mapping, Tuple

import numpy as np

Columns = Mapping[str, np.ndarray]


def column(columns: Columns, name: str) -> np.ndarray:
    """Column ``name`` as a float array (KeyError naming the column if the result lacks it)."""
    try:
        return np.asarray(columns[name], dtype=np.float64)
    except KeyError:
        raise KeyError(f"result column {name!r} is missing") from None


def _error_quaternion(columns: Columns) -> Tuple[np.ndarray, np.ndarray]:
    """(w, v) of the unit quaternion of R_d^T R: conj(q_d) * q, q the plant's quaternion and
    q_d = (cos(psi_d/2), 0, 0, sin(psi_d/2)) * (cos(theta_d/2), 0, sin(theta_d/2), 0)."""
    q = np.stack([column(columns, f"plant.q{i}") for i in range(4)], axis=-1)
    th = 0.5 * column(columns, "runner.theta_d")
    ps = 0.5 * column(columns, "runner.psi_d")
    ct, st, cp, sp = np.cos(th), np.sin(th), np.cos(ps), np.sin(ps)
    d = np.stack([cp * ct, -sp * st, cp * st, sp * ct], axis=-1)       # q_d, scalar first
    dw, dv = d[:, 0], -d[:, 1:]                                         # conj(q_d)
    w, v = q[:, 0], q[:, 1:]
    ew = dw * w - np.sum(dv * v, axis=-1)
    ev = dw[:, None] * v + w[:, None] * dv + np.cross(dv, v)
    return ew, ev


def attitude_error_vector(columns: Columns) -> np.ndarray:
    """err(t_k) = vee(log(R_d^T R)) (rad, rows of 3) from the plant's attitude and the setpoint."""
    ew, ev = _error_quaternion(columns)
    norm_v = np.linalg.norm(ev, axis=-1)
    angle = 2.0 * np.arctan2(norm_v, np.abs(ew))
    # angle / sin(angle / 2) -> 2 as the angle -> 0; the sign of w picks the short way round.
    scale = np.where(norm_v > 1e-300, angle / np.where(norm_v > 1e-300, norm_v, 1.0), 2.0)
    return (np.sign(ew) + (ew == 0.0))[:, None] * scale[:, None] * ev


def attitude_error(columns: Columns) -> np.ndarray:
    """e(t_k) = |vee(log(R_d^T R))| (rad), the angle between the plant's and the desired attitude."""
    ew, ev = _error_quaternion(columns)
    return 2.0 * np.arctan2(np.linalg.norm(ev, axis=-1), np.abs(ew))


def eps_magnitude(eps: float) -> float:
    """abs(eps) as the angle f(alpha) turns by, in [0, pi]: eps = 2 pi - 0.1 is a rotation by -0.1."""
    a = math.fmod(abs(eps), 2.0 * math.pi)
    return min(a, 2.0 * math.pi - a)


#: Margin of the acceptance bound on the attitude error beyond the method's residual 2 abs(eps).
ACCEPTANCE_MARGIN = 0.15


def acceptance_bound(eps: float) -> float:
    """The attitude error a run must stay below after its transients: 2 abs(eps) + 0.15 rad.

    The transverse-function method leaves a residual of up to 2 abs(eps) (R_e -> f(a_d)^T f(a));
    abs(eps) is taken as a rotation angle, so the sign of eps never loosens the bound.
    """
    return 2.0 * eps_magnitude(eps) + ACCEPTANCE_MARGIN
