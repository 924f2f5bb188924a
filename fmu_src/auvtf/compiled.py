"""Which variant of the core this process runs: the plain Python modules, or the same modules
compiled ahead of time by mypyc (``build_fmu.py``, docs/interface.md, "The compiled core").

The compiled extension modules are built from these very sources and give the same floats bit
for bit (compiled without floating-point contraction or fast-math; a test compares both variants
on both paper scenarios). They live in a directory of their own, never next to the sources:

- inside an FMU: ``resources/auvtf/_compiled/`` (the FMU carries them beside the .py files);
- in the repository: ``build/compiled/<abi>/``, where ``build_fmu.py`` compiles them.

``activate`` (called by ``auvtf/__init__.py``) puts such a directory in front of the package's
``__path__`` when its stamp says it was compiled from byte-identical sources for this
interpreter's ABI and its shared library loads; otherwise the .py files are imported and
``CORE.reason`` says why. ``AUVTF_CORE=pure`` in the environment forces the .py files.

Standard library only, never compiled itself: ``build_fmu.py`` loads this file by path for the
digest and the names below.
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.machinery
import json
import os
import sys
from pathlib import Path
from typing import List, NamedTuple, Optional

#: The modules compiled (the hot path of a co-simulation step: the plant, the controllers and
#: what they call). The others (parameter declarations, scenarios, registry) stay Python.
COMPILED_MODULES = ("so3", "plant", "plant6dof", "transverse", "it2fls", "predictor", "roll",
                    "controller", "proposed", "comparison", "scenario", "closed_loop")
#: mypyc's group: its shared library is the submodule ``auvtf.core__mypyc``.
GROUP_NAME = "auvtf.core"
#: The directory of the compiled modules inside the package (in an FMU).
DIR_NAME = "_compiled"
STAMP_NAME = "core_stamp.json"
#: ``AUVTF_CORE=pure`` forces the plain Python modules (tests, comparisons).
MODE_ENV = "AUVTF_CORE"
#: The extension-module suffix of this interpreter, e.g. ``.cpython-311-x86_64-linux-gnu.so``.
EXT_SUFFIX = importlib.machinery.EXTENSION_SUFFIXES[0]


def abi_tag(ext_suffix: str = EXT_SUFFIX) -> str:
    """``cpython-311-x86_64-linux-gnu`` of ``.cpython-311-x86_64-linux-gnu.so``."""
    return ext_suffix.strip(".").rsplit(".", 1)[0]


class Variant(NamedTuple):
    """The core this process runs: compiled (from ``where``, for ``abi``) or not (``reason``)."""

    compiled: bool
    abi: str = ""
    where: str = ""
    reason: str = ""

    def describe(self) -> str:
        return (f"compiled (mypyc, {self.abi})" if self.compiled
                else f"pure Python ({self.reason})" if self.reason else "pure Python")


def sources_digest(package_dir: Path | str) -> str:
    """SHA-256 over the package's .py files (name and content, length-prefixed, in name order)."""
    h = hashlib.sha256()
    for path in sorted(Path(package_dir).glob("*.py")):
        name, data = path.name.encode(), path.read_bytes()
        h.update(len(name).to_bytes(8, "little") + name + len(data).to_bytes(8, "little") + data)
    return h.hexdigest()


def read_stamp(directory: Path) -> Optional[dict]:
    try:
        stamp = json.loads((directory / STAMP_NAME).read_text())
    except (OSError, ValueError):
        return None
    return stamp if isinstance(stamp, dict) else None


def candidates(package_dir: Path) -> List[Path]:
    """Where compiled modules of this package may be: its own ``_compiled`` (an FMU), then the
    repository's ``build/compiled/<abi>`` (``fmu_src/auvtf`` -> ``build/compiled/<abi>``)."""
    return [package_dir / DIR_NAME, package_dir.parent.parent / "build" / "compiled" / abi_tag()]


def activate(package_path: List[str], environ: "os._Environ[str] | dict" = os.environ) -> Variant:
    """Put the compiled modules of these sources in front of ``package_path`` (the package's
    ``__path__``) if there are any for this interpreter; the variant this process will run."""
    package_dir = Path(package_path[-1])
    if environ.get(MODE_ENV, "").strip().lower() == "pure":
        return Variant(False, reason=f"{MODE_ENV}=pure")
    reason = ""
    digest: Optional[str] = None
    for directory in candidates(package_dir):
        stamp = read_stamp(directory)
        if stamp is None:
            continue
        if stamp.get("ext_suffix") != EXT_SUFFIX:
            reason = reason or (f"compiled for {abi_tag(str(stamp.get('ext_suffix', '?')))}, "
                                f"this interpreter is {abi_tag()}")
            continue
        digest = digest or sources_digest(package_dir)
        if stamp.get("sources") != digest:
            reason = reason or f"{directory} was compiled from other sources"
            continue
        package_path.insert(0, str(directory))
        try:
            importlib.import_module(f"{__package__}.{GROUP_NAME.rsplit('.', 1)[1]}__mypyc")
        except (ImportError, OSError) as exc:
            package_path.remove(str(directory))
            reason = reason or f"cannot load {directory}: {' '.join(str(exc).split())}"
            sys.modules.pop(f"{__package__}.{GROUP_NAME.rsplit('.', 1)[1]}__mypyc", None)
            continue
        return Variant(True, abi_tag(), str(directory))
    return Variant(False, reason=reason or "no compiled modules")
