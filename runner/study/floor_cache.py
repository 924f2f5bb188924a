"""The actuator floors on disk: each is computed once per machine, not once per ``compare``.

A floor (``runner.study.floor.actuator_floor``) depends on the scenario, the plant coefficients
and the preview flag only, and takes about a second to compute, most of it importing scipy's
optimizer. ``cached_floor`` keeps each result as JSON in the cache directory, under a key that
hashes everything the result depends on: the sources of the floor and of the core modules it
uses (``auvtf.plant``, ``auvtf.scenario``), the scenario's and the plant's ``repr`` (every
field), the preview flag and the numpy and scipy versions. Any change to one of them is another
key, so an entry is never stale; old entries are simply no longer read.

Where: ``$AUVTF_CACHE_DIR/floors`` if that is set (``off``: no cache, every call computes),
else ``$XDG_CACHE_HOME/auvtf/floors``, else ``~/.cache/auvtf/floors``. An entry that does not
read back as a floor (a truncated file) is computed again and replaced; a directory that cannot
be written is reported in one line on stderr and the floor is computed each time. Entries are
written atomically (``runner.common.files.AtomicFile``), so concurrent processes at worst compute the same
floor twice.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import sys
from pathlib import Path
from typing import Any, Dict, Optional

import auvtf
from auvtf.plant import PlantParams
from auvtf.scenario import Scenario

from ..common.files import AtomicFile

#: Environment variable naming the cache directory (``off`` disables the cache).
CACHE_ENV = "AUVTF_CACHE_DIR"
#: Bumped when the entry format changes.
FORMAT = 1
_SOURCES = (Path(__file__).with_name("floor.py"), Path(auvtf.__file__).with_name("plant.py"),
            Path(auvtf.__file__).with_name("scenario.py"))
_warned = False


def cache_dir() -> Optional[Path]:
    """The directory of the floor entries (None: caching is off)."""
    root = os.environ.get(CACHE_ENV)
    if root is not None:
        return None if root.strip().lower() == "off" else Path(root) / "floors"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg else Path.home() / ".cache") / "auvtf" / "floors"


def cache_key(scenario: Scenario, plant: PlantParams, preview: bool) -> str:
    """The hash of everything a floor depends on (see the module docstring)."""
    import numpy
    import scipy
    h = hashlib.sha256()
    for path in _SOURCES:
        h.update(path.read_bytes())
    h.update(json.dumps([FORMAT, repr(scenario), repr(plant), preview, numpy.__version__,
                         scipy.__version__]).encode())
    return h.hexdigest()


def _encode(floor: Any) -> str:
    return json.dumps(dataclasses.asdict(floor), allow_nan=False)


def _decode(text: str) -> Any:
    from .floor import Floor, Manoeuvre
    d: Dict[str, Any] = json.loads(text)
    d["manoeuvres"] = tuple(Manoeuvre(**m) for m in d["manoeuvres"])
    d["torque"], d["torque_itse"] = tuple(d["torque"]), tuple(d["torque_itse"])
    return Floor(**d)


def cached_floor(scenario: Scenario, plant: PlantParams = PlantParams(), preview: bool = False) -> Any:
    """``actuator_floor(scenario, plant, preview)``, read from the cache if it is there (and
    written to it if not). Raises what ``actuator_floor`` raises (ValueError: no floor)."""
    directory = cache_dir()
    path = None if directory is None else directory / f"{cache_key(scenario, plant, preview)}.json"
    if path is not None and path.is_file():
        try:
            return _decode(path.read_text(encoding="utf-8"))
        except (OSError, ValueError, TypeError, KeyError):
            pass                                    # unreadable: computed again and replaced below
    from .floor import actuator_floor
    floor = actuator_floor(scenario, plant, preview)
    if path is not None:
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            entry = AtomicFile(path)                # not write_files: no write_group defers it
            try:
                entry.file.write(_encode(floor))
                entry.finish()
                entry.commit()
            finally:
                entry.discard()
        except OSError as exc:
            _warn(f"note: the floor cache {path.parent} cannot be written ({exc.strerror or exc}); "
                  f"computing the actuator floor each time (set {CACHE_ENV} to another directory, or to off)")
    return floor


def _warn(line: str) -> None:
    global _warned
    if not _warned:
        print(line, file=sys.stderr)
        _warned = True
