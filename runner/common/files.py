"""Writing files so that nothing half written ever sits under a final name, and no empty
directory is left behind.

``write_files({path: writer})`` writes each file to a temporary file beside it (``.<name>.<pid>.
<random>.tmp``; ``writer`` is a callable given the text file, or ``bytes`` written as they are),
flushed and fsynced, and renames them over the final names (``os.replace``) only once all are
complete. Before the renames it calls ``before_commit`` (the command's point of no
return, ``runner.common.interrupt.commit``): if that raises, or anything fails before, every
temporary file is removed, no final file is touched, and the directories ``write_files``
created are removed again.

``write_group()`` widens this to several ``write_files`` calls (in one process): inside the
block the calls write their temporary files and the group renames them all at its end, after
its own ``before_commit``; files staged elsewhere (figures drawn by worker processes into a
staging directory) join with ``group.move(src, dest)``.

``NewDirs(root)`` remembers which directories exist under ``root``; ``prune()`` removes the
empty ones created since (an interrupted command that wrote nothing leaves no directory).

Imports only the standard library.
"""

from __future__ import annotations

import os
import secrets
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator, List, Mapping, Optional, Set, Tuple

from . import interrupt


class AtomicFile:
    """A temporary file beside ``path`` (text, or bytes if ``binary``); ``commit()`` renames it
    over ``path``, ``discard()`` removes it."""

    def __init__(self, path: Path, binary: bool = False) -> None:
        self.path = path
        # os.open with 0o666 (not mkstemp's 0o600): the final file gets the usual umask mode.
        self.tmp = path.with_name(f".{path.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
        fd = os.open(self.tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666)
        self.file: Any = (os.fdopen(fd, "wb") if binary else
                          os.fdopen(fd, "w", encoding="utf-8", newline="\n"))

    def finish(self) -> None:
        """Flush the data to disk (before any rename)."""
        self.file.flush()
        os.fsync(self.file.fileno())
        self.file.close()

    def commit(self) -> None:
        os.replace(self.tmp, self.path)

    def discard(self) -> None:
        if not self.file.closed:
            self.file.close()
        self.tmp.unlink(missing_ok=True)


def make_dirs(directory: Path) -> List[Path]:
    """``mkdir -p directory``; returns the directories it created, outermost first."""
    missing: List[Path] = []
    d = Path(directory)
    while not d.exists() and d != d.parent:
        missing.append(d)
        d = d.parent
    created: List[Path] = []
    for d in reversed(missing):
        try:
            d.mkdir()
        except FileExistsError:
            continue
        created.append(d)
    return created


def remove_empty(dirs: List[Path]) -> None:
    """Remove those of ``dirs`` (outermost first) that are empty, innermost first."""
    for d in reversed(dirs):
        try:
            d.rmdir()
        except OSError:
            pass


class WriteGroup:
    """Temporary files (and staged files) renamed together at the end of ``write_group``."""

    def __init__(self) -> None:
        self.files: List[AtomicFile] = []
        self.moves: List[Tuple[Path, Path]] = []
        self.created: List[Path] = []

    def move(self, src: Path, dest: Path) -> None:
        """Rename the file ``src`` (complete by the end of the block) to ``dest`` when the group
        commits; if it does not, ``src`` is removed."""
        self.moves.append((Path(src), Path(dest)))

    def make_dirs(self, directory: Path) -> None:
        """``mkdir -p directory``, undone (if still empty) when the group does not commit."""
        self.created += make_dirs(Path(directory))

    def _commit(self) -> None:
        for src, dest in self.moves:
            self.created += make_dirs(dest.parent)
            os.replace(src, dest)
        for af in self.files:
            af.commit()

    def _discard(self) -> None:
        for af in self.files:
            af.discard()
        for src, _ in self.moves:
            src.unlink(missing_ok=True)
        remove_empty(self.created)


_GROUPS: List[WriteGroup] = []


@contextmanager
def write_group(before_commit: Optional[Callable[[], None]] = None) -> Iterator[WriteGroup]:
    """Collect the ``write_files`` of the block and commit them together (module docstring)."""
    group = WriteGroup()
    _GROUPS.append(group)
    try:
        try:
            yield group
        finally:
            _GROUPS.remove(group)
        if before_commit is not None:
            before_commit()
        group._commit()
    except BaseException:
        group._discard()
        raise
    finally:
        for af in group.files:          # after a commit: nothing left to remove
            af.tmp.unlink(missing_ok=True)


def write_files(contents: Mapping[Path, Any], before_commit: Optional[Callable[[], None]] = None) -> None:
    """Write several files atomically: ``contents`` maps path -> writer(file) callable, or
    path -> ``bytes`` (written in binary mode).

    All temporary files are completed before ``before_commit()`` and then the first rename; on
    any error every temporary file is removed, no final file is touched and the directories
    created for them are removed. Inside ``write_group`` the renames wait for the group.
    """
    pending: List[AtomicFile] = []
    created: List[Path] = []
    try:
        for path, writer in contents.items():
            created += make_dirs(Path(path).parent)
            af = AtomicFile(Path(path), binary=isinstance(writer, bytes))
            pending.append(af)
            if isinstance(writer, bytes):
                af.file.write(writer)
            else:
                writer(af.file)
            af.finish()
            interrupt.event(f"wrote {af.path.name}")
        if _GROUPS:
            _GROUPS[-1].files += pending
            _GROUPS[-1].created += created
            pending = []
            return
        if before_commit is not None:
            before_commit()
        for af in pending:
            af.commit()
    except BaseException:
        for af in pending:
            af.discard()
        pending = []
        remove_empty(created)
        raise
    finally:
        for af in pending:
            af.discard()


class NewDirs:
    """The directories under ``root`` (and ``root``'s missing ancestors) that exist now;
    ``prune()`` removes the empty directories created since, deepest first."""

    def __init__(self, root: Path | str) -> None:
        self.root = Path(root).absolute()
        top = self.root
        while not top.exists() and top != top.parent:
            top = top.parent
        # The outermost directory that may be created: root's first missing ancestor.
        self.start = self.root
        while self.start.parent != top and self.start != top:
            self.start = self.start.parent
        self.before: Set[str] = set()
        if self.root.is_dir():
            self.before = {d for d, _, _ in os.walk(self.root)}
        self.before.update(str(p) for p in (top, *top.parents))

    def prune(self) -> None:
        if not self.start.is_dir():
            return
        for d, _, _ in os.walk(self.start, topdown=False):
            if d in self.before:
                continue
            try:
                os.rmdir(d)
            except OSError:
                pass
