"""Build the project's FMI 2.0 co-simulation FMUs with pythonfmu, reproducibly and incrementally.

    python build_fmu.py [--out DIR] [--force]

Every FMU listed in :data:`FMUS` is rebuilt only when the digest of what goes into it (script,
shared packages without caches, pythonfmu's files, build options, this file) differs from the
stamp stored inside the existing FMU (``resources/build_stamp.json``).  Each build runs pythonfmu
in a fresh interpreter on a clean staged copy of the sources, so no stale module from this process
and no ``__pycache__``/editor file can end up in the FMU.  The GUID is uuid5 of the digest and the
archive is repacked with sorted entries and fixed timestamps, so identical sources give a
byte-identical FMU.  The .fmu is written atomically (temp file + os.replace).

The compiled core (docs/interface.md, "The compiled core"): before the FMUs, the hot modules of
``auvtf`` (``auvtf.compiled.COMPILED_MODULES``) are compiled by mypyc into
``build/compiled/<abi>/`` (once per change of the sources, the compiler or mypy: a key over those
is stored in the directory's stamp) without floating-point contraction or fast-math, and every
FMU carries them in ``resources/auvtf/_compiled/`` next to the .py files; the digest covers them.
Without mypyc or a C compiler (or with ``--pure`` / ``AUVTF_CORE=pure``) the FMUs carry the pure
Python core, and the build says so in one line.

The modelDescription's generationDateAndTime is reproducible too (``generation_date``):
``SOURCE_DATE_EPOCH`` if set, else the committer time of the newest commit that changed the
FMU's sources (its script, the packages, this file), else 1980-01-01 (the archive entries'
date) outside a git checkout. It is part of the digest, so an FMU is rebuilt when it changes.
"""
from __future__ import annotations

import argparse
import hashlib
import importlib.util
import json
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Optional, Sequence

ROOT = Path(__file__).resolve().parent
SRC = ROOT / "fmu_src"
DEFAULT_OUT = ROOT / "build" / "fmu"
#: Packages every FMU embeds (uniquely named: FMUs share the host's module cache).
DEFAULT_PACKAGES: tuple[Path, ...] = (SRC / "auvtf", SRC / "auvtf_fmi")
#: CoSimulation capabilities passed to pythonfmu (FmuBase implements FMU state end to end).
DEFAULT_OPTIONS: Mapping[str, bool] = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True}
STAMP_NAME = "resources/build_stamp.json"
#: Environment variables read by auvtf_fmi.base.FmuBase.to_xml (kept in sync by name only).
SOURCE_DIGEST_ENV = "AUVTF_FMI_SOURCE_DIGEST"
GENERATION_DATE_ENV = "AUVTF_FMI_GENERATION_DATE"
_ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def _load_files_module() -> Any:
    """``auvtf_fmi/files.py`` loaded by path under a private name: importing the package
    ``auvtf_fmi`` would import pythonfmu into the host's module cache, which FMUs share."""
    spec = importlib.util.spec_from_file_location("_auvtf_build_files", SRC / "auvtf_fmi" / "files.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_files = _load_files_module()


def _load_compiled_module() -> Any:
    """``auvtf/compiled.py`` by path under a private name (as ``_load_files_module``)."""
    spec = importlib.util.spec_from_file_location("_auvtf_build_compiled", SRC / "auvtf" / "compiled.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


_compiled = _load_compiled_module()
#: The package whose hot modules are compiled.
CORE_PACKAGE = SRC / "auvtf"
COMPILED_ROOT = ROOT / "build" / "compiled"
#: C flags of the compiled core: no FMA contraction, no fast-math (bit-identical to CPython's
#: float arithmetic); the prefix map and no debug info make the objects independent of the
#: staging directory (reproducible).
CORE_CFLAGS = ("-ffp-contract=off", "-fno-fast-math")
_COMPILE_CHILD = """
import json, os, sys
from setuptools import setup
from mypyc.build import mypycify
a = json.loads(sys.argv[1])
setup(name="auvtf-core", ext_modules=mypycify(a["paths"], opt_level="3", debug_level="0", group_name=a["group"]),
      script_args=["build_ext", "--inplace"])
"""

_CHILD = """
import json, sys
from pythonfmu import FmuBuilder
a = json.loads(sys.argv[1])
FmuBuilder.build_FMU(a["script"], dest=a["dest"], project_files=a["packages"], **a["options"])
"""


@dataclass(frozen=True)
class FmuSpec:
    """One FMU: its script (class name == file stem) and the packages it embeds."""

    script: Path
    packages: tuple[Path, ...] = DEFAULT_PACKAGES
    options: Mapping[str, bool] = field(default_factory=lambda: dict(DEFAULT_OPTIONS))

    @property
    def name(self) -> str:
        """FMU name (= script stem = model identifier)."""
        return self.script.stem


#: The FMUs of the project: plant, the three controllers, and the scenario's saturation and
#: signals for masters that cannot compute them (libcosim; see runner/cosim/osp.py).
FMUS: tuple[FmuSpec, ...] = (
    FmuSpec(SRC / "AuvPlant.py"),
    FmuSpec(SRC / "TransverseFuzzyController.py"),
    FmuSpec(SRC / "QuatTransverseController.py"),
    FmuSpec(SRC / "ObserverAuxController.py"),
    FmuSpec(SRC / "TorqueSaturation.py"),
    FmuSpec(SRC / "ScenarioSignals.py"),
)


class BuildError(Exception):
    """A build that cannot proceed; status 2 = bad input (missing file), 1 = build failure."""

    def __init__(self, message: str, status: int = 1):
        super().__init__(message)
        self.status = status


def _rel(p: Path) -> str:
    """p relative to the repository (or as given) for messages."""
    try:
        return p.resolve().relative_to(ROOT).as_posix()
    except ValueError:
        return str(p)


def package_files(pkg: Path) -> dict[str, Path]:
    """Files of a package directory keyed by their path inside the FMU's resources."""
    return _files.tree_files(pkg, prefix=f"{pkg.name}/")


def _pythonfmu_dir() -> Path:
    """The installed pythonfmu package, which the build interpreter copies into each FMU.

    Located through the distribution metadata, not ``import``: once a host process has loaded a
    pythonfmu FMU, ``sys.modules["pythonfmu"]`` is that FMU's embedded copy (without binaries).
    """
    import importlib.metadata as md
    try:
        path = Path(md.distribution("pythonfmu").locate_file("pythonfmu"))
    except md.PackageNotFoundError:
        spec = importlib.util.find_spec("pythonfmu")
        path = Path(spec.origin).parent if spec is not None and spec.origin else Path()
    if not (path / "resources" / "binaries").is_dir():
        raise BuildError("pythonfmu (with its binaries) is not installed in this interpreter", 2)
    return path


def source_digest(files: Mapping[str, Path], options: Mapping[str, bool], name: str,
                  date: str = "") -> str:
    """SHA-256 over everything that determines the FMU's content (``date``: its generation date)."""
    pfmu = _pythonfmu_dir()
    items = dict(files)
    items.update({f"pythonfmu/{p.name}": p for p in pfmu.glob("*.py")})
    items.update({f"binaries/{p.relative_to(pfmu / 'resources' / 'binaries').as_posix()}": p
                  for p in (pfmu / "resources" / "binaries").rglob("*") if p.is_file()})
    items["build_fmu.py"] = Path(__file__)
    header = json.dumps({"name": name, "options": dict(sorted(options.items())), "date": date}).encode()
    return _files.digest_files(items, header)


def generation_date(sources: Sequence[Path], environ: Mapping[str, str] = os.environ) -> str:
    """The FMU's generationDateAndTime, UTC ISO 8601 (module docstring): SOURCE_DATE_EPOCH, else
    the committer time of the newest commit that touched ``sources``, else the archive date."""
    import datetime as dt
    epoch = environ.get("SOURCE_DATE_EPOCH", "").strip()
    if not epoch.isdigit():
        try:
            proc = subprocess.run(["git", "log", "-1", "--format=%ct", "--", *map(str, sources)], cwd=ROOT,
                                  capture_output=True, text=True, timeout=60)
            epoch = proc.stdout.strip() if proc.returncode == 0 else ""
        except (OSError, subprocess.SubprocessError):
            epoch = ""
    if not epoch.isdigit():
        return "%04d-%02d-%02dT%02d:%02d:%02dZ" % _ZIP_DATE
    return dt.datetime.fromtimestamp(int(epoch), dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ")


def read_stamp(fmu: Path) -> Optional[dict]:
    """The build stamp stored in an FMU, or None if absent or unreadable."""
    try:
        with zipfile.ZipFile(fmu) as zf:
            return json.loads(zf.read(STAMP_NAME))
    except (OSError, KeyError, ValueError, zipfile.BadZipFile):
        return None


def _check_inputs(script: Path, packages: Sequence[Path]) -> None:
    """Raise BuildError (status 2) for a missing or misnamed source."""
    if not script.is_file():
        raise BuildError(f"{_rel(script)}: no such FMU script", 2)
    if script.suffix != ".py" or not script.stem.isidentifier():
        raise BuildError(f"{_rel(script)}: an FMU script must be an importable .py file", 2)
    for pkg in packages:
        if not (pkg / "__init__.py").is_file():
            raise BuildError(f"{_rel(pkg)}: no such package (needed by {script.name})", 2)
        if pkg.name in (script.stem, "pythonfmu"):
            raise BuildError(f"{_rel(pkg)}: package name clashes with {pkg.name}", 2)


def _run_pythonfmu(script: Path, packages: Sequence[Path], options: Mapping[str, bool],
                   digest: str, date: str, out: Path) -> None:
    """Run pythonfmu's builder in a fresh interpreter (no module cache, no bytecode files)."""
    env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1", **{SOURCE_DIGEST_ENV: digest, GENERATION_DATE_ENV: date})
    args = {"script": str(script), "dest": str(out), "packages": [str(p) for p in packages],
            "options": dict(options)}
    proc = subprocess.run([sys.executable, "-c", _CHILD, json.dumps(args)], cwd=out, env=env,
                          capture_output=True, text=True)
    if proc.returncode != 0:
        lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
        raise BuildError(f"{script.name}: pythonfmu failed: {lines[-1] if lines else proc.returncode}")


def _repack(built: Path, dest: Path, stamp: dict) -> None:
    """Write built (+ stamp) to dest atomically with sorted entries and fixed timestamps."""
    tmp = dest.with_name(f".{dest.name}.{os.getpid()}.tmp")
    try:
        with zipfile.ZipFile(built) as src, zipfile.ZipFile(tmp, "w", zipfile.ZIP_DEFLATED) as zf:
            entries = {i.filename: src.read(i) for i in src.infolist() if not i.is_dir()}
            bad = [n for n in entries if _files.SKIP_DIRS & set(n.split("/")) or n.endswith(_files.SKIP_SUFFIXES)]
            if bad:
                raise BuildError(f"{dest.name}: unexpected files in the FMU: {bad}")
            entries[STAMP_NAME] = json.dumps(stamp, indent=1, sort_keys=True).encode()
            for name in sorted(entries):
                info = zipfile.ZipInfo(name, _ZIP_DATE)
                info.compress_type = zipfile.ZIP_DEFLATED
                info.external_attr = (0o755 if name.startswith("binaries/") else 0o644) << 16
                zf.writestr(info, entries[name])
        os.replace(tmp, dest)
    finally:
        tmp.unlink(missing_ok=True)


def _model_guid(fmu: Path) -> str:
    """The guid attribute of an FMU's modelDescription.xml."""
    import xml.etree.ElementTree as ET
    with zipfile.ZipFile(fmu) as zf:
        return ET.fromstring(zf.read("modelDescription.xml")).get("guid", "")


@dataclass(frozen=True)
class Core:
    """The core the FMUs carry: compiled modules (``directory``, with its ``stamp``) or none."""

    directory: Optional[Path] = None
    stamp: Mapping[str, Any] = field(default_factory=dict)
    reason: str = ""

    def files(self) -> dict[str, Path]:
        """The compiled files keyed by their path inside the FMU's resources."""
        if self.directory is None:
            return {}
        return {f"{CORE_PACKAGE.name}/{_compiled.DIR_NAME}/{p.name}": p
                for p in sorted(self.directory.iterdir()) if p.is_file()}

    def describe(self) -> Mapping[str, Any]:
        """The build stamp's ``core`` entry (``python -m runner info`` shows it)."""
        if self.directory is None:
            return {"variant": "pure", "reason": self.reason}
        return {"variant": "compiled", **{k: self.stamp[k] for k in ("abi", "compiler", "mypy", "cflags", "modules")}}


def _c_compiler() -> Optional[list[str]]:
    """The C compiler setuptools would use (sysconfig's CC), if it runs."""
    import shlex
    import sysconfig
    cc = shlex.split(sysconfig.get_config_var("CC") or "cc")
    cc = shlex.split(os.environ.get("CC", "")) or cc
    return cc if cc and shutil.which(cc[0]) else None


def _compiler_version(cc: Sequence[str]) -> str:
    try:
        proc = subprocess.run([*cc, "--version"], capture_output=True, text=True, timeout=60)
    except (OSError, subprocess.SubprocessError):
        return "?"
    return (proc.stdout.splitlines() or ["?"])[0].strip()


def compiled_core(pure: bool = False, root: Path = COMPILED_ROOT,
                  log: Optional[Callable[[str], None]] = print) -> Core:
    """The compiled core for this interpreter, compiled into ``root/<abi>`` unless its stamp's key
    (sources, mypy, compiler, flags) is current; a pure core (and one line saying why) without
    mypyc or a C compiler, with ``pure`` or ``AUVTF_CORE=pure``, or if compiling fails (its
    ``reason`` says why; ``build_all`` logs it in one line when it builds an FMU with it)."""
    def pure_core(reason: str) -> Core:
        return Core(reason=reason)

    if pure or os.environ.get(_compiled.MODE_ENV, "").strip().lower() == "pure":
        return pure_core("asked for (--pure or AUVTF_CORE=pure)")
    import importlib.metadata as md
    try:
        mypy_version = md.version("mypy")
    except md.PackageNotFoundError:
        return pure_core("mypy (mypyc) is not installed: building pure-Python FMUs")
    cc = _c_compiler()
    if cc is None:
        return pure_core("no C compiler found (sysconfig CC / $CC): building pure-Python FMUs")
    modules = list(_compiled.COMPILED_MODULES)
    key_items = {"sources": _compiled.sources_digest(CORE_PACKAGE), "mypy": mypy_version,
                 "compiler": _compiler_version(cc), "cflags": " ".join(CORE_CFLAGS), "modules": modules,
                 "ext_suffix": _compiled.EXT_SUFFIX, "abi": _compiled.abi_tag(), "group": _compiled.GROUP_NAME,
                 "child": _COMPILE_CHILD}
    key = hashlib.sha256(json.dumps(key_items, sort_keys=True).encode()).hexdigest()
    dest = root / _compiled.abi_tag()
    stamp = _compiled.read_stamp(dest)
    if stamp is not None and stamp.get("key") == key:
        return Core(dest, stamp)
    if log:
        log(f"compiling   the core with mypyc {mypy_version} ({len(modules)} modules, {key_items['compiler']})")
    root.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="auvtf_core_", dir=root) as tmpd:
        stage = Path(tmpd, "src")
        (stage / CORE_PACKAGE.name).mkdir(parents=True)
        for path in CORE_PACKAGE.glob("*.py"):
            shutil.copyfile(path, stage / CORE_PACKAGE.name / path.name)
        flags = [*CORE_CFLAGS, f"-ffile-prefix-map={stage}=."]
        env = dict(os.environ, PYTHONDONTWRITEBYTECODE="1",
                   CFLAGS=" ".join([os.environ.get("CFLAGS", ""), *flags]).strip())
        args = {"paths": [f"{CORE_PACKAGE.name}/{m}.py" for m in modules], "group": _compiled.GROUP_NAME}
        proc = subprocess.run([sys.executable, "-c", _COMPILE_CHILD, json.dumps(args)], cwd=stage, env=env,
                              capture_output=True, text=True)
        built = sorted((stage / CORE_PACKAGE.name).glob(f"*{_compiled.EXT_SUFFIX}"))
        if proc.returncode != 0 or len(built) != len(modules) + 1:
            lines = [ln for ln in (proc.stdout + proc.stderr).splitlines() if "error" in ln.lower()]
            core = pure_core(f"compiling the core failed ({lines[0].strip() if lines else proc.returncode}): "
                             "building pure-Python FMUs")
            if log:
                log(f"pure-Python core: {core.reason}")
            return core
        out = Path(tmpd, "out")
        out.mkdir()
        for path in built:
            shutil.copyfile(path, out / path.name)
        stamp = {**key_items, "key": key}
        del stamp["child"]
        (out / _compiled.STAMP_NAME).write_text(json.dumps(stamp, indent=1, sort_keys=True) + "\n")
        try:
            if dest.exists():
                shutil.rmtree(dest)
            os.replace(out, dest)
        except OSError as exc:              # another build put the same key there meanwhile
            other = _compiled.read_stamp(dest)
            if other is None or other.get("key") != key:
                raise BuildError(f"cannot write the compiled core to {_rel(dest)}: {exc}") from None
    return Core(dest, stamp)


def build_fmu(script: Path | str, out_dir: Path | str = DEFAULT_OUT,
              packages: Iterable[Path | str] = DEFAULT_PACKAGES, force: bool = False,
              options: Optional[Mapping[str, bool]] = None,
              log: Optional[Callable[[str], None]] = print, core: Optional[Core] = None) -> tuple[Path, bool]:
    """Build one FMU into out_dir/<stem>.fmu unless its stamp is current; returns (path, built).

    ``core``: the compiled modules it carries in ``resources/auvtf/_compiled`` (default: this
    interpreter's ``compiled_core()``; ``Core()`` for none)."""
    if core is None:
        core = compiled_core(log=log)
    script = Path(script).resolve()
    packages = [Path(p).resolve() for p in packages]
    options = dict(DEFAULT_OPTIONS if options is None else options)
    _check_inputs(script, packages)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    dest = out_dir / f"{script.stem}.fmu"
    with tempfile.TemporaryDirectory(prefix="auvtf_fmu_") as tmpd:
        stage = Path(tmpd, "src")
        stage.mkdir()
        staged_script = stage / script.name
        shutil.copyfile(script, staged_script)
        files = {script.name: staged_script}
        for pkg in packages:
            for rel, path in package_files(pkg).items():
                target = stage / rel
                target.parent.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(path, target)
                files[rel] = target
            if pkg.name == CORE_PACKAGE.name:
                for rel, path in core.files().items():
                    target = stage / rel
                    target.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(path, target)
                    files[rel] = target
        date = generation_date([script, *packages, Path(__file__)])
        digest = source_digest(files, options, script.stem, date)
        stamp = read_stamp(dest) if dest.is_file() else None
        if not force and stamp is not None and stamp.get("digest") == digest:
            if log:
                log(f"up to date  {_rel(dest)}")
            return dest, False
        built_dir = Path(tmpd, "out")
        built_dir.mkdir()
        _run_pythonfmu(staged_script, [stage / p.name for p in packages], options, digest, date, built_dir)
        built = built_dir / f"{script.stem}.fmu"
        if not built.is_file():
            made = ", ".join(p.name for p in built_dir.glob("*.fmu")) or "nothing"
            raise BuildError(f"{script.name}: expected {built.name} but pythonfmu produced {made} "
                             "(the model class must be named like the script)")
        new_stamp = {"digest": digest, "guid": _model_guid(built), "script": script.name,
                     "files": sorted(files), "generation_date": date, "core": dict(core.describe())}
        _repack(built, dest, new_stamp)
    if log:
        log(f"built       {_rel(dest)}  guid {new_stamp['guid']}")
    return dest, True


def build_all(out_dir: Path | str = DEFAULT_OUT, force: bool = False,
              specs: Optional[Sequence[FmuSpec]] = None,
              log: Optional[Callable[[str], None]] = print, pure: bool = False) -> list[Path]:
    """Build every FMU of the table (all sources are checked before anything is built), each
    with the compiled core (``compiled_core``) unless ``pure`` or none can be compiled."""
    specs = FMUS if specs is None else specs
    missing = [_rel(s.script) for s in specs if not s.script.is_file()]
    if missing:
        raise BuildError("missing FMU script(s): " + ", ".join(missing), 2)
    for s in specs:
        _check_inputs(s.script, s.packages)
    core = compiled_core(pure, log=log)
    paths, said = [], False
    for s in specs:
        path, built = build_fmu(s.script, out_dir, s.packages, force, s.options, log, core)
        paths.append(path)
        if built and core.directory is None and not said and log:
            log(f"pure-Python core: {core.reason}")     # once, when an FMU was built with it
            said = True
    return paths


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Command line entry point; returns the exit status."""
    ap = argparse.ArgumentParser(description="Build the project's FMUs (only what changed).")
    ap.add_argument("--out", type=Path, default=DEFAULT_OUT, help="output directory")
    ap.add_argument("--force", action="store_true", help="rebuild even if up to date")
    ap.add_argument("--pure", action="store_true", help="carry the pure-Python core only (no mypyc)")
    a = ap.parse_args(argv)
    try:
        build_all(a.out, a.force, pure=a.pure)
    except BuildError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return exc.status
    return 0


if __name__ == "__main__":
    sys.exit(main())
