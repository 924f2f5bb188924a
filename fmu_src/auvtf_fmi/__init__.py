"""FMI glue shared by every FMU of the project (a uniquely named package: pythonfmu FMUs share
the host's module cache).  See :mod:`auvtf_fmi.base` for the API."""
from .base import (
    DISPLAY_UNITS,
    GUID_NAMESPACE,
    SOURCE_DIGEST_ENV,
    UNITS,
    FmuBase,
    Input,
    InvalidParameter,
    Output,
    Parameter,
    Var,
    guid_from_digest,
    tree_digest,
)

__all__ = [
    "DISPLAY_UNITS",
    "GUID_NAMESPACE",
    "SOURCE_DIGEST_ENV",
    "UNITS",
    "FmuBase",
    "Input",
    "InvalidParameter",
    "Output",
    "Parameter",
    "Var",
    "guid_from_digest",
    "tree_digest",
]
