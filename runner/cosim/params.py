"""Parameter names and values for the plant and the controllers, checked against their dataclasses.

The parameter dataclasses of the core (``auvtf.plant.PlantParams`` and
``auvtf.plant6dof.SixDofParams`` for the plant, each controller's ``ControllerSpec.params``)
define which parameters exist and their Python type (float, int, str, bool); every field is an
FMU parameter of the same name. The plant's two classes are one namespace here (``PLANT``, the
plant FMU's parameters); the plant's ``model`` decides which of them apply (``check_plant``:
a parameter of the other model is an error). This module turns TOML values and
``--set NAME=VALUE`` text into correctly typed overrides, and every mistake into a one-line
``UsageError`` naming the parameter.
"""

from __future__ import annotations

import dataclasses
import difflib
import typing
from dataclasses import fields
from functools import lru_cache
from typing import Any, Dict, Mapping, Optional, Tuple

from auvtf.closed_loop import make_params
from auvtf.plant import PlantParams
from auvtf.plant6dof import SHARED_PARAMETERS, SixDofParams
from auvtf.registry import CONTROLLERS, controller_spec

from ..common.errors import UsageError

#: Targets of an override: the plant FMU and the controller FMU (also the CSV instance names).
TARGETS = ("plant", "controller")


@lru_cache(maxsize=None)
def field_types(params_type: type) -> Dict[str, type]:
    """Field name -> Python type (resolved: the core uses ``from __future__ import annotations``)."""
    hints = typing.get_type_hints(params_type)
    return {f.name: hints[f.name] for f in fields(params_type)}


#: The plant FMU's parameter classes: the attitude model's (with ``model`` and the parameters both
#: models read, ``auvtf.plant6dof.SHARED_PARAMETERS``) and the 6-DOF model's.
PLANT_CLASSES = (PlantParams, SixDofParams)


def _union(name: str, classes: Tuple[type, ...]) -> type:
    """A dataclass with every field of ``classes`` (names, types, defaults and metadata)."""
    specs = [(f.name, field_types(c)[f.name], dataclasses.field(default=f.default, metadata=f.metadata))
             for c in classes for f in fields(c)]
    names = [n for n, _, _ in specs]
    assert len(set(names)) == len(names), "the plant's parameter classes share a field name"
    return dataclasses.make_dataclass(name, specs, frozen=True)


#: The plant target's parameters: the fields of ``PLANT_CLASSES`` (only their names, types and
#: defaults are used; ``validate`` checks values with the core's classes, ``check_plant``).
PLANT = _union("PlantParameters", PLANT_CLASSES)
PLANT_LABEL = "the plant (PlantParams, SixDofParams)"


def plant_model_of(name: str) -> Optional[str]:
    """The plant model a plant parameter belongs to: ``"6dof"`` (``SixDofParams``), ``"attitude"``
    (the other ``PlantParams`` fields) or None (``model`` and the parameters both models read)."""
    if name in field_types(SixDofParams):
        return "6dof"
    if name == "model" or name in SHARED_PARAMETERS:
        return None
    return "attitude"


def check_plant(overrides: Mapping[str, Any], where: str = "") -> Tuple[PlantParams, SixDofParams]:
    """The plant's two parameter classes with ``overrides`` (names of ``PLANT``), validated by the
    core (``PlantParams.validate``, ``SixDofParams.validate``); a UsageError for an invalid value
    and for a parameter of the model that ``model`` does not choose. ``roll_mode = "free"`` is
    accepted with the 6-DOF model, whose roll is always free (the bundled 6-DOF scenarios say so);
    ``"locked"`` is not."""
    for name in overrides:
        if name not in field_types(PLANT):
            raise unknown_parameter(name, PLANT, where)
    model = validate(PlantParams, {k: v for k, v in overrides.items() if k == "model"}, where).model
    for name, value in overrides.items():
        owner = plant_model_of(name)
        if owner is None or owner == model or (name == "roll_mode" and value == "free"):
            continue
        if name == "roll_mode":
            raise UsageError(f"{where}parameter 'roll_mode' = {value!r} belongs to the attitude plant model, "
                             f"but model = {model!r} (its roll is always free: leave roll_mode out or set it to 'free')")
        raise UsageError(f"{where}parameter {name!r} belongs to the {owner} plant model, but model = {model!r} "
                         f"(set model = {owner!r} to use it, or leave {name!r} out)")
    attitude = validate(PlantParams, {k: v for k, v in overrides.items() if k in field_types(PlantParams)}, where)
    six = validate(SixDofParams, {k: v for k, v in overrides.items() if k in field_types(SixDofParams)}, where)
    return attitude, six


def check_controller(name: str) -> str:
    """``name`` if it is a registered controller, else a UsageError listing them."""
    if name not in CONTROLLERS:
        raise UsageError(f"unknown controller {name!r}: choose one of {', '.join(CONTROLLERS)}")
    return name


def params_type(target: str, controller: str) -> type:
    """The parameter dataclass of ``target`` ('plant' or 'controller') for ``controller``."""
    if target == "plant":
        return PLANT
    if target == "controller":
        return controller_spec(check_controller(controller)).params
    raise UsageError(f"unknown parameter target {target!r}: use plant or controller")


def suggest(name: str, candidates: typing.Iterable[str]) -> str:
    close = difflib.get_close_matches(name, list(candidates), n=1)
    return f" (did you mean {close[0]!r}?)" if close else ""


def unknown_parameter(name: str, ptype: type, where: str) -> UsageError:
    """The error for a name that is not a field of ``ptype``."""
    label = PLANT_LABEL if ptype is PLANT else ptype.__name__
    return UsageError(f"{where}unknown parameter {name!r} for {label}{suggest(name, field_types(ptype))}")


def _type_label(tp: type) -> str:
    return {float: "a number", int: "an integer", str: "a string", bool: "a boolean"}.get(tp, tp.__name__)


def value_label(value: Any) -> str:
    kind = {bool: "boolean", int: "integer", float: "float", str: "string", list: "array",
            dict: "table"}.get(type(value), type(value).__name__)
    return f"{kind} {value!r}"


def check_value(ptype: type, name: str, value: Any, where: str = "") -> Any:
    """``value`` (e.g. from TOML) converted to the field's type; wrong types are a UsageError.

    A float field accepts an integer (converted to float); no other conversion is made (a bool
    is not a number, a string is not parsed).
    """
    types = field_types(ptype)
    if name not in types:
        raise unknown_parameter(name, ptype, where)
    tp = types[name]
    if tp is float and type(value) in (int, float):
        return float(value)
    if type(value) is tp:
        return value
    raise UsageError(f"{where}parameter {name!r}: expected {_type_label(tp)}, got {value_label(value)}")


def parse_value(ptype: type, name: str, text: str, where: str = "") -> Any:
    """``text`` (from ``--set``) parsed as the field's type: int, float, str or bool."""
    types = field_types(ptype)
    if name not in types:
        raise unknown_parameter(name, ptype, where)
    tp = types[name]
    try:
        if tp is bool:
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return text.lower() in ("true", "1")
        return tp(text)
    except ValueError:
        raise UsageError(f"{where}parameter {name!r}: expected {_type_label(tp)}, got {text!r}") from None


def validate(ptype: type, overrides: Mapping[str, Any], where: str = "") -> Any:
    """The parameter dataclass with ``overrides``; an invalid value is a UsageError (the plant's
    ``PLANT``: the pair of ``check_plant``)."""
    if ptype is PLANT:
        return check_plant(overrides, where)
    try:
        return make_params(ptype, overrides)
    except (ValueError, TypeError) as exc:
        raise UsageError(f"{where}{exc}") from None


def parse_assignment(text: str, controller: str) -> Tuple[str, str, Any]:
    """``NAME=VALUE`` from ``--set`` as (target, name, typed value).

    NAME is ``plant.NAME``, ``controller.NAME`` or a bare NAME looked up in the plant's and the
    chosen controller's parameters (an error if it is in both or in neither).
    """
    where = f"--set {text}: "
    if "=" not in text:
        raise UsageError(f"{where}expected NAME=VALUE, e.g. controller.eps=0.05")
    key, raw = (s.strip() for s in text.split("=", 1))
    if not key:
        raise UsageError(f"{where}missing parameter name before '='")
    target, dot, name = key.partition(".")
    if dot:
        if target not in TARGETS:
            raise UsageError(f"{where}unknown target {target!r}: use plant.NAME or controller.NAME")
        ptype = params_type(target, controller)
        return target, name, parse_value(ptype, name, raw, where)
    found = [t for t in TARGETS if key in field_types(params_type(t, controller))]
    if len(found) > 1:
        raise UsageError(f"{where}{key!r} is a plant and a controller parameter: "
                         f"write plant.{key} or controller.{key}")
    if not found:
        names = list(field_types(PLANT)) + list(field_types(params_type("controller", controller)))
        raise UsageError(f"{where}unknown parameter {key!r} (not a plant or {controller} controller "
                         f"parameter){suggest(key, names)}")
    ptype = params_type(found[0], controller)
    return found[0], key, parse_value(ptype, key, raw, where)

