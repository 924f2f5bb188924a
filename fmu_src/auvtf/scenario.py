"""What a scenario fixes besides the models: setpoint schedule, disturbance, actuator limits.

Used by the in-process reference simulation and by the runner (which loads scenarios from TOML
into these types), so the co-simulation and its reference compute the same signals.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence, Tuple

from .signals import Vec2, reduce_fields
from .so3 import Vec3


def clip_torque(tau: Vec2, limit: float) -> Vec2:
    """(tau_y, tau_z) clipped to [-limit, limit] each: the actuator saturation."""
    return (min(max(tau[0], -limit), limit), min(max(tau[1], -limit), limit))


@dataclass(frozen=True)
class SetpointSegment:
    """Hold (theta_d, psi_d) up to and including time ``until`` (s)."""

    def __reduce__(self) -> Tuple[Any, ...]:
        return reduce_fields(self)

    until: float
    theta_d: float
    psi_d: float


def setpoints_text(setpoints: Sequence[SetpointSegment]) -> str:
    """A schedule as text: ``until theta_d psi_d`` segments (s, rad, rad) separated by ``"; "``,
    the numbers in ``repr`` (``parse_setpoints`` reads them back bit for bit). The form the
    ScenarioSignals FMU's ``setpoints`` parameter takes."""
    return "; ".join(f"{s.until!r} {s.theta_d!r} {s.psi_d!r}" for s in setpoints)


def parse_setpoints(text: str) -> Tuple[SetpointSegment, ...]:
    """The segments of a ``setpoints_text``; ValueError with the reason if it is malformed."""
    segments = []
    for part in text.split(";"):
        fields = part.split()
        if not fields:
            continue
        if len(fields) != 3:
            raise ValueError(f"segment {part.strip()!r} must be 'until theta_d psi_d'")
        try:
            until, theta_d, psi_d = (float(f) for f in fields)
        except ValueError:
            raise ValueError(f"segment {part.strip()!r} is not three numbers") from None
        if not all(math.isfinite(x) for x in (until, theta_d, psi_d)):
            raise ValueError(f"segment {part.strip()!r} has a non-finite number")
        segments.append(SetpointSegment(until, theta_d, psi_d))
    if not segments:
        raise ValueError("at least one segment 'until theta_d psi_d' is needed")
    untils = [s.until for s in segments]
    if any(b <= a for a, b in zip(untils, untils[1:])):
        raise ValueError("the 'until' times must increase")
    if not untils[-1] > 0.0:
        raise ValueError("the last 'until' must be > 0")
    return tuple(segments)


@dataclass(frozen=True)
class SinusoidalDisturbance:
    """tau_d(t) = sin_amp * sin(w t) + cos_amp * cos(w t), per axis (roll, pitch, yaw), N m.

    Defaults: the paper's ocean disturbance, w = 0.02 pi rad/s.
    """

    def __reduce__(self) -> Tuple[Any, ...]:
        return reduce_fields(self)

    omega: float = 0.02 * math.pi
    sin_amp: Vec3 = (-0.1, 0.2, -0.2)
    cos_amp: Vec3 = (0.2, -0.3, 0.1)

    def __call__(self, t: float) -> Vec3:
        s, c = math.sin(self.omega * t), math.cos(self.omega * t)
        a, b = self.sin_amp, self.cos_amp
        return (a[0] * s + b[0] * c, a[1] * s + b[1] * c, a[2] * s + b[2] * c)


@dataclass(frozen=True)
class Scenario:
    """One experiment: duration, communication step, setpoints, disturbance, torque limit."""

    def __reduce__(self) -> Tuple[Any, ...]:
        return reduce_fields(self)

    name: str
    stop_time: float
    setpoints: Tuple[SetpointSegment, ...]
    step: float = 0.1
    torque_limit: float = 15.0
    disturbance: SinusoidalDisturbance = field(default_factory=SinusoidalDisturbance)
    initial_euler: Vec3 = (0.0, 0.0, 0.0)       # phi, theta, psi (rad)
    initial_omega: Vec3 = (0.0, 0.0, 0.0)       # rad/s
    description: str = ""

    def __post_init__(self) -> None:
        if not (math.isfinite(self.stop_time) and self.stop_time > 0.0):
            raise ValueError(f"stop_time = {self.stop_time!r}: must be finite and > 0")
        if not (math.isfinite(self.step) and 0.0 < self.step <= self.stop_time):
            raise ValueError(f"step = {self.step!r}: must be in (0, stop_time]")
        if not (self.torque_limit > 0.0):
            raise ValueError(f"torque_limit = {self.torque_limit!r}: must be > 0")
        if not self.setpoints:
            raise ValueError("setpoints: at least one segment is needed")
        untils = [s.until for s in self.setpoints]
        if any(b <= a for a, b in zip(untils, untils[1:])):
            raise ValueError(f"setpoints: 'until' times must increase, got {untils}")

    @property
    def steps(self) -> int:
        """Number of communication steps; the time grid is t_k = k * step, k = 0..steps."""
        return int(round(self.stop_time / self.step))

    def time(self, k: int) -> float:
        return k * self.step

    def setpoint(self, t: float) -> Tuple[float, float]:
        """(theta_d, psi_d) at time t: the first segment whose ``until`` is >= t (last one after)."""
        for seg in self.setpoints:
            if t <= seg.until:
                return (seg.theta_d, seg.psi_d)
        last = self.setpoints[-1]
        return (last.theta_d, last.psi_d)

    def saturate(self, tau: Vec2) -> Vec2:
        return clip_torque(tau, self.torque_limit)


def paper_scenario(number: int) -> Scenario:
    """The paper's Sec. 4 scenarios (with the schedule erratum of docs/model.md, "Errata of the scenarios")."""
    if number == 1:
        return Scenario("scenario1", 800.0, (SetpointSegment(800.0, math.radians(90.0), 0.0),),
                        description="hold a vertical dive: theta_d = 90 deg, psi_d = 0, 800 s")
    if number == 2:
        return Scenario("scenario2", 1000.0, (SetpointSegment(500.0, math.radians(75.0), 0.0),
                                              SetpointSegment(1000.0, math.radians(-75.0), 0.0)),
                        description="theta_d = +75 deg up to 500 s, then -75 deg, psi_d = 0, 1000 s")
    raise ValueError(f"unknown paper scenario {number!r}: 1 or 2")
