"""The controllers the project ships, by their command-line name."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Dict

from .comparison import (Comparison1Params, Comparison2Params, ObserverAuxController,
                         QuatTransverseController)
from .controller import SampledAttitudeController
from .proposed import ProposedParams, TransverseFuzzyController


@dataclass(frozen=True)
class ControllerSpec:
    """How to make one controller: its core class, parameter type and FMU model identifier."""

    name: str
    fmu_name: str
    model: Callable[[Any], SampledAttitudeController]
    params: type
    summary: str


CONTROLLERS: Dict[str, ControllerSpec] = {
    "proposed": ControllerSpec("proposed", "TransverseFuzzyController", TransverseFuzzyController,
                               ProposedParams, "the paper's transverse-function + IT2-FLS controller"),
    "comparison1": ControllerSpec("comparison1", "QuatTransverseController", QuatTransverseController,
                                  Comparison1Params, "Comparison 1 (reconstructed): quaternion error, exact nominal model"),
    "comparison2": ControllerSpec("comparison2", "ObserverAuxController", ObserverAuxController,
                                  Comparison2Params, "Comparison 2 (reconstructed): disturbance observer + Chen-Ge auxiliary system"),
}


def controller_spec(name: str) -> ControllerSpec:
    try:
        return CONTROLLERS[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}: choose one of {', '.join(CONTROLLERS)}") from None
