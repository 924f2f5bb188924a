"""ScenarioSignals.fmu: a scenario's setpoint schedule and ocean disturbance as FMU outputs.

For masters that cannot compute the runner's signals themselves (libcosim): the values are
``auvtf.scenario.Scenario.setpoint`` and ``SinusoidalDisturbance`` (the runner's own functions),
so both produce bit-identical signals at the same time points.

Semantics: a source that looks ahead. After ``doStep(t, h)`` the outputs are the values at
t + h; after initialization they are the values at the experiment's start time. In a Jacobi
master (every FMU steps on the values transferred after the previous step) a consumer stepping
from t therefore reads the signals at t, exactly what the runner feeds it: sources add no delay.

The schedule is the String parameter ``setpoints``: segments ``until theta_d psi_d`` (s, rad,
rad) separated by ``;``, e.g. ``"500 1.3089969389957472 0; 1000 -1.3089969389957472 0"``; each
setpoint holds up to and including t = until, the last one also after it (``Scenario.setpoint``).
"""

from __future__ import annotations

import math
from typing import Optional, Sequence, Tuple

from auvtf.scenario import Scenario, SetpointSegment, SinusoidalDisturbance
from auvtf_fmi import FmuBase, InvalidParameter, Output, Parameter

_DEFAULT = SinusoidalDisturbance()
_AXES = ("x", "y", "z")


def parse_setpoints(text: str) -> Tuple[SetpointSegment, ...]:
    """The segments of a ``setpoints`` string; ValueError with the reason if it is malformed."""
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


def _setpoints_problem(text: str) -> Optional[str]:
    try:
        parse_setpoints(text)
    except ValueError as exc:
        return str(exc)
    return None


class ScenarioSignals(FmuBase):
    description = ("Setpoint schedule (theta_d, psi_d) and sinusoidal ocean disturbance tau_d of a "
                   "scenario (auvtf.scenario); after doStep(t, h) the outputs are the values at t + h")
    VARIABLES = (
        Output("theta_d", "rad", "pitch setpoint (Z-Y-X Euler angle) at the next communication point",
               initial="calculated"),
        Output("psi_d", "rad", "yaw setpoint (Z-Y-X Euler angle) at the next communication point",
               initial="calculated"),
        Output("tau_d_x", "N.m", "roll disturbance torque at the next communication point", initial="calculated"),
        Output("tau_d_y", "N.m", "pitch disturbance torque at the next communication point", initial="calculated"),
        Output("tau_d_z", "N.m", "yaw disturbance torque at the next communication point", initial="calculated"),
        Parameter("disturbance_omega", "rad/s", "disturbance angular frequency w", _DEFAULT.omega),
        *(Parameter(f"disturbance_sin_{a}", "N.m", f"disturbance amplitude of sin(w t), {a} axis", v)
          for a, v in zip(_AXES, _DEFAULT.sin_amp)),
        *(Parameter(f"disturbance_cos_{a}", "N.m", f"disturbance amplitude of cos(w t), {a} axis", v)
          for a, v in zip(_AXES, _DEFAULT.cos_amp)),
        Parameter("setpoints", None, "setpoint schedule: 'until theta_d psi_d' segments (s, rad, rad) "
                  "separated by ';'; each holds up to and including t = until, the last one after it",
                  f"800.0 {math.pi / 2!r} 0.0", check=_setpoints_problem),
    )

    def on_create(self) -> None:
        self.scenario: Scenario | None = None

    def on_initialize(self) -> None:
        p = self.params()
        try:
            segments = parse_setpoints(p["setpoints"])
        except ValueError as exc:
            raise InvalidParameter("setpoints", p["setpoints"], str(exc)) from None
        disturbance = SinusoidalDisturbance(
            p["disturbance_omega"], tuple(p[f"disturbance_sin_{a}"] for a in _AXES),
            tuple(p[f"disturbance_cos_{a}"] for a in _AXES))
        # Only setpoint() and disturbance() are used; the schedule's end stands in for stop_time.
        end = segments[-1].until
        self.scenario = Scenario("scenario_signals", end, segments, step=end, disturbance=disturbance)
        self.set_outputs(self._at(self.start_time))

    def on_step(self, t: float, h: float) -> Sequence[float]:
        return self._at(t + h)

    def _at(self, t: float) -> list[float]:
        theta_d, psi_d = self.scenario.setpoint(t)
        dx, dy, dz = self.scenario.disturbance(t)
        return [theta_d, psi_d, dx, dy, dz]
