"""A small fmpy host for tests: one FMU2Slave with a Python log callback and by-name access.

Deliberately simple (fmpy's convenience calls, by-name lookups): it is the second, independent
FMI host against which the runner's optimized master is checked.
"""
from __future__ import annotations

from ctypes import byref

from fmpy.fmi1 import calloc, free
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy


class Instance:
    """One fmpy FMU2Slave with a Python log callback (through fmpy's printf proxy)."""

    def __init__(self, unzipdir: str, md, name: str = "demo", logging: bool = True):
        self.md = md
        self.messages: list[tuple[int, str]] = []
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(self._log)
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        addLoggerProxy(byref(cb))
        self.callbacks = cb  # keep alive as long as the instance
        self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate(callbacks=cb, loggingOn=logging)
        self.var = {v.name: v for v in md.modelVariables}

    def _log(self, env, instance, status, category, message) -> None:
        self.messages.append((status, message.decode("utf-8")))

    def log_text(self) -> str:
        """All messages so far, one per line."""
        return "\n".join(m for _, m in self.messages)

    def set(self, **values) -> None:
        """Set variables by name with the setter of their type."""
        for name, x in values.items():
            v = self.var[name]
            getattr(self.fmu, f"set{v.type}")([v.valueReference], [x])

    def get(self, *names):
        """Values by name (bytes decoded for Strings)."""
        out = []
        for name in names:
            v = self.var[name]
            x = getattr(self.fmu, f"get{v.type}")([v.valueReference])[0]
            out.append(x.decode() if isinstance(x, bytes) else x)
        return out

    def init(self, **params) -> None:
        """setupExperiment, parameters, enter/exit initialization mode."""
        self.fmu.setupExperiment(startTime=0.0)
        self.set(**params)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def vrs(self, prefix: str, n: int) -> list[int]:
        """Value references of prefix0 .. prefix{n-1}."""
        return [self.var[f"{prefix}{k}"].valueReference for k in range(n)]

    def close(self) -> None:
        """Terminate and free (also frees the library reference)."""
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()


def open_fmu(path, name: str) -> Instance:
    """Extract (once per path) and instantiate an FMU with logging on."""
    from fmpy import extract, read_model_description

    md = read_model_description(str(path))
    unzip = _EXTRACTED.get(str(path))
    if unzip is None:
        unzip = _EXTRACTED[str(path)] = extract(str(path))
    return Instance(unzip, md, name=name)


_EXTRACTED: dict = {}

PLANT_OUT = ("R11", "R12", "R13", "R21", "R22", "R23", "R31", "R32", "R33", "omega_x", "omega_y", "omega_z")


def gauss_seidel(plant: Instance, ctrl: Instance, scenario, steps: int):
    """The contract's Gauss-Seidel loop, written plainly by name; returns rows of
    (t, plant outputs R and omega, tau_cmd, err, applied torques)."""
    rows = []
    applied_prev = (0.0, 0.0)
    h = scenario.step
    for k in range(steps + 1):
        t = scenario.time(k)
        y = plant.get(*PLANT_OUT)
        theta_d, psi_d = scenario.setpoint(t)
        ctrl.set(**dict(zip(PLANT_OUT, y)), theta_d=theta_d, psi_d=psi_d,
                 tau_y_applied=applied_prev[0], tau_z_applied=applied_prev[1])
        ctrl.fmu.doStep(t, h)
        cmd = ctrl.get("tau_y_cmd", "tau_z_cmd", "err_x", "err_y", "err_z")
        applied = scenario.saturate((cmd[0], cmd[1]))
        d = scenario.disturbance(t)
        rows.append((t, *y, *cmd, *applied))
        if k < steps:
            plant.set(tau_y=applied[0], tau_z=applied[1], tau_d_x=d[0], tau_d_y=d[1], tau_d_z=d[2])
            plant.fmu.doStep(t, h)
        applied_prev = applied
    return rows
