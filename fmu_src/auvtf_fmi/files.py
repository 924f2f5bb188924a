"""Which source files go into an FMU, and the digest over them (standard library only).

One definition for ``build_fmu.py`` (which loads this file by path, so the build never imports
pythonfmu into a host's module cache) and for ``FmuBase``'s GUID when an FMU is built with the
pythonfmu command line instead.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Dict, Mapping

#: Never packed: caches, compiled bytecode and editor backups (dotfiles are skipped too).
SKIP_DIRS = frozenset({"__pycache__"})
SKIP_SUFFIXES = (".pyc", ".pyo", "~", ".swp")


def wanted(name: str) -> bool:
    """Whether a file of this name belongs into an FMU."""
    return not name.startswith(".") and not name.endswith(SKIP_SUFFIXES)


def tree_files(root: Path | str, prefix: str = "") -> Dict[str, Path]:
    """The wanted files under root, keyed by ``prefix`` + their relative POSIX path."""
    root = Path(root)
    out: Dict[str, Path] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if d not in SKIP_DIRS and not d.startswith("."))
        for name in sorted(filenames):
            if wanted(name):
                path = Path(dirpath, name)
                out[prefix + path.relative_to(root).as_posix()] = path
    return out


def digest_files(files: Mapping[str, Path], header: bytes = b"") -> str:
    """SHA-256 over header and each (name, content) in name order, length-prefixed."""
    h = hashlib.sha256()
    h.update(header)
    for rel in sorted(files):
        name, data = rel.encode(), files[rel].read_bytes()
        h.update(len(name).to_bytes(8, "little") + name + len(data).to_bytes(8, "little") + data)
    return h.hexdigest()


def tree_digest(root: Path | str) -> str:
    """The digest of the wanted files under root (reproducible GUIDs without build_fmu.py)."""
    return digest_files(tree_files(root))
