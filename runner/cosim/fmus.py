"""Where the FMUs are and how they are built: ``build_fmu.build_all`` from the repository root.

``repo_root`` is the directory that holds ``runner/`` and ``build_fmu.py``; the FMUs are built
into ``<repo>/build/fmu`` (``default_fmu_dir``) unless a command is given another directory.
"""

from __future__ import annotations

import hashlib
import importlib
import sys
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional

from ..common.errors import BuildFailed, UsageError


def repo_root() -> Path:
    """The repository (the directory that holds ``runner/`` and ``build_fmu.py``)."""
    return Path(__file__).resolve().parents[2]


def default_fmu_dir() -> Path:
    """Where ``build_fmu.build_all()`` puts the FMUs: ``<repo>/build/fmu``."""
    return repo_root() / "build" / "fmu"


def fmu_file(model: str, fmu_dir: Optional[Path] = None) -> Path:
    """``<fmu_dir>/<model>.fmu``."""
    return Path(fmu_dir if fmu_dir is not None else default_fmu_dir()) / f"{model}.fmu"


#: The tool of the per-parameter annotation saying what a parameter admits (``auvtf_fmi.base``'s
#: ADMISSIBLE_TOOL; kept in sync by name: the runner never imports the FMU glue).
ADMISSIBLE_TOOL = "auvtf_fmi"


def admissible_texts(path: Path) -> Dict[str, str]:
    """Parameter name -> what it admits (``(0, inf)``, ``rule | positive | negative``), as the
    FMU's modelDescription declares it (a ``Tool`` annotation of each ScalarVariable)."""
    import zipfile
    from xml.etree import ElementTree as ET
    with zipfile.ZipFile(path) as zf:
        root = ET.fromstring(zf.read("modelDescription.xml"))
    out: Dict[str, str] = {}
    for sv in root.iter("ScalarVariable"):
        for tool in sv.iterfind("Annotations/Tool"):
            found = tool.find("Admissible")
            if tool.get("name") == ADMISSIBLE_TOOL and found is not None:
                out[sv.get("name", "")] = found.get("text", "")
    return out


#: Where an FMU carries the compiled core and its stamp (``auvtf.compiled``'s DIR_NAME and
#: STAMP_NAME inside the embedded package).
CORE_STAMP = "resources/auvtf/_compiled/core_stamp.json"


def core_variant(path: Path) -> str:
    """Which core an FMU carries, as one line: compiled (by which mypy, for which ABI, and whether
    this interpreter can load it) or pure Python."""
    import json
    import zipfile

    import auvtf
    from auvtf.compiled import EXT_SUFFIX, abi_tag
    try:
        with zipfile.ZipFile(path) as zf:
            stamp = json.loads(zf.read(CORE_STAMP)) if CORE_STAMP in zf.namelist() else None
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        return f"unreadable: {' '.join(str(exc).split())}"
    if not isinstance(stamp, dict):
        return "pure Python"
    abi = stamp.get("abi", "?")
    if stamp.get("ext_suffix") != EXT_SUFFIX:
        here = f"this interpreter ({abi_tag()}) would run its pure-Python modules"
    elif auvtf.CORE.compiled:
        here = "this process runs the compiled core"
    else:
        here = f"this process runs the pure-Python core: {auvtf.CORE.reason}"
    return f"compiled (mypyc {stamp.get('mypy', '?')}, {abi}; {here})"


def sha256_of(path: Path) -> str:
    """Hex SHA-256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _build_module() -> Any:
    """``build_fmu`` from the repository root (next to ``runner/``)."""
    root = str(repo_root())
    if root not in sys.path:
        sys.path.insert(0, root)
    try:
        return importlib.import_module("build_fmu")
    except ModuleNotFoundError as exc:
        if exc.name != "build_fmu":
            raise
        raise UsageError(f"cannot build the FMUs: build_fmu.py not found in {root} "
                         "(use --no-build with prebuilt FMUs in --fmu-dir)") from None


def build_fmus(fmu_dir: Path, force: bool = False,
               log: Optional[Callable[[str], None]] = print) -> List[Path]:
    """``build_fmu.build_all`` (rebuilds only stale FMUs); build errors become BuildFailed."""
    bf = _build_module()
    try:
        return bf.build_all(out_dir=fmu_dir, force=force, log=log)
    except bf.BuildError as exc:
        raise BuildFailed(f"building the FMUs failed: {exc}", getattr(exc, "status", 1)) from None


def build_log(line: str) -> None:
    """The ``log`` of ``build_fmus`` before a run: report only FMUs that were actually (re)built, on stderr."""
    if not line.startswith("up to date"):
        print(line, file=sys.stderr)
