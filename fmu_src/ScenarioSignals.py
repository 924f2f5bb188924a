"""ScenarioSignals.fmu: a scenario's setpoint schedule and ocean disturbance as FMU outputs.

For masters that cannot compute the runner's signals themselves (libcosim): the values are
``auvtf.scenario.Scenario.setpoint`` and ``SinusoidalDisturbance`` (the runner's own functions),
so both produce bit-identical signals at the same time points.

Semantics: a source that looks ahead. After ``doStep(t, h)`` the outputs are the values at
t + h; after initialization they are the values at the experiment's start time. In a Jacobi
master (every FMU steps on the values transferred after the previous step) a consumer stepping
from t therefore reads the signals at t, exactly what the runner feeds it: sources add no delay.

The schedule is the String parameter ``setpoints`` (``auvtf.scenario.setpoints_text`` /
``parse_setpoints``): segments ``until theta_d psi_d`` (s, rad, rad) separated by ``;``, e.g. ``"500 1.3089969389957472 0; 1000 -1.3089969389957472 0"``; each
setpoint holds up to and including t = until, the last one also after it (``Scenario.setpoint``).
A time within ``TIME_TOLERANCE`` (relative) of an ``until`` counts as that ``until``: a master
that accumulates its time by repeated addition (fmpy's SSP simulator: 0.1 + 0.1 + 0.1 =
0.30000000000000004) switches at the same step as one that computes k h.
"""

from __future__ import annotations

import math
from typing import Optional, Sequence

from auvtf.scenario import Scenario, SinusoidalDisturbance, parse_setpoints
from auvtf_fmi import FmuBase, InvalidParameter, Output, Parameter
from auvtf_fmi.base import TIME_TOLERANCE

_DEFAULT = SinusoidalDisturbance()
_AXES = ("x", "y", "z")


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
                  f"800.0 {math.pi / 2!r} 0.0", check=_setpoints_problem,
                  admissible="'until theta_d psi_d' segments, 'until' increasing, the last one > 0"),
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
        theta_d, psi_d = self.scenario.setpoint(self._on_schedule(t))
        dx, dy, dz = self.scenario.disturbance(t)
        return [theta_d, psi_d, dx, dy, dz]

    def _on_schedule(self, t: float) -> float:
        """t, or the ``until`` it lies within ``TIME_TOLERANCE`` of (module docstring)."""
        for seg in self.scenario.setpoints:
            if abs(t - seg.until) <= TIME_TOLERANCE * max(1.0, abs(seg.until)):
                return seg.until
        return t
