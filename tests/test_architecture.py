"""The runner's layers and the absence of import circles, from the source (``ast``, nothing imported).

Every ``import`` counts, also those inside functions (lazy imports are still arrows). The layers
(``runner/__init__.py``): ``runner.common`` at the bottom, then ``runner.cosim``, then
``runner.study`` and ``runner.checks`` side by side, then ``runner.campaign`` (on top of
``runner.study``), then ``runner.cli``, which only
``runner.__main__`` imports. ``studies/`` may use the runner but not its command line, and the
core (``fmu_src``) uses neither.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Set, Tuple

ROOT = Path(__file__).resolve().parents[1]

#: layer -> the layers its modules may import (besides itself and the top package ``runner``).
ALLOWED: Dict[str, Set[str]] = {
    "common": set(),
    "cosim": {"common"},
    "study": {"common", "cosim"},
    "checks": {"common", "cosim"},
    "campaign": {"common", "cosim", "study"},
    "cli": {"common", "cosim", "study", "checks", "campaign"},
    "main": {"cli", "common"},        # common: the SIGINT handler, installed before the imports
    "studies": {"common", "cosim", "study", "checks", "campaign"},
}

Graph = Dict[str, Set[str]]


def module_names(root: Path, packages: Iterable[str], scripts: Iterable[str] = ()) -> Dict[str, Path]:
    """Dotted name -> file for every module below the ``packages`` (directories with
    ``__init__.py``) and every ``.py`` file directly in the ``scripts`` directories
    (``scripts/x.py`` is ``scripts.x``: the studies import each other by their bare names)."""
    out: Dict[str, Path] = {}
    for pkg in packages:
        for path in sorted((root / pkg).rglob("*.py")):
            parts = list(path.relative_to(root).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    for d in scripts:
        for path in sorted((root / d).glob("*.py")):
            out[f"{d}.{path.stem}"] = path
    return out


def _resolve(target: str, modules: Dict[str, Path], sibling_prefix: Optional[str]) -> Optional[str]:
    """The module of ``modules`` an import of ``target`` loads (the longest known prefix)."""
    candidates = [target] + ([f"{sibling_prefix}.{target}"] if sibling_prefix else [])
    for cand in candidates:
        parts = cand.split(".")
        for n in range(len(parts), 0, -1):
            name = ".".join(parts[:n])
            if name in modules:
                return name
    return None


def imports_of(name: str, path: Path, modules: Dict[str, Path]) -> Set[str]:
    """The modules of ``modules`` that ``name`` imports anywhere in its file (also in functions)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    is_pkg = path.name == "__init__.py"
    package = name if is_pkg else name.rpartition(".")[0]
    # A script directory's files import each other by bare name (it is on sys.path).
    sibling = package if package and package not in modules else None
    targets: List[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base_parts = package.split(".")
                base_parts = base_parts[:len(base_parts) - (node.level - 1)]
                base = ".".join(base_parts + ([node.module] if node.module else []))
            else:
                base = node.module or ""
            # ``from a.b import c``: the module a.b.c if there is one, else a.b (longest prefix).
            targets += [f"{base}.{alias.name}" for alias in node.names]
    out: Set[str] = set()
    for t in targets:
        mod = _resolve(t, modules, sibling)
        if mod is None or mod == name:
            continue
        out.add(mod)
        parts = mod.split(".")             # importing a.b.c runs the packages a and a.b first
        out.update(".".join(parts[:n]) for n in range(1, len(parts)) if ".".join(parts[:n]) in modules)
    out.discard(name)
    return out


def import_graph(root: Path, packages: Iterable[str], scripts: Iterable[str] = ()) -> Graph:
    modules = module_names(root, packages, scripts)
    return {name: imports_of(name, path, modules) for name, path in modules.items()}


def cycles(graph: Graph) -> List[List[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: Dict[str, int] = {}
    low: Dict[str, int] = {}
    stack: List[str] = []
    on_stack: Set[str] = set()
    found: List[List[str]] = []
    counter = [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def layer(name: str) -> Optional[str]:
    """The layer of a runner or studies module; None for the top package ``runner`` itself."""
    parts = name.split(".")
    if parts[0] == "studies":
        return "studies"
    if parts[0] != "runner" or len(parts) == 1:
        return None
    return {"cli": "cli", "__main__": "main"}.get(parts[1], parts[1])


def layer_violations(graph: Graph) -> List[Tuple[str, str]]:
    """(importer, imported) pairs that break ALLOWED, or that import ``runner.cli`` at all
    from anywhere but ``runner.__main__``."""
    bad = []
    for src, targets in sorted(graph.items()):
        src_layer = layer(src)
        for dst in sorted(targets):
            dst_layer = layer(dst)
            if src_layer is None or dst_layer is None or dst_layer == src_layer:
                continue
            if src_layer not in ALLOWED or dst_layer not in ALLOWED[src_layer]:
                bad.append((src, dst))
    return bad


def _project_graph() -> Graph:
    return import_graph(ROOT, ["runner"], ["studies"])


def test_every_runner_module_is_in_a_known_layer():
    unknown = [m for m in _project_graph() if layer(m) not in ALLOWED and m != "runner"]
    assert not unknown, f"modules outside the layers of runner/__init__.py: {unknown}"


def test_no_import_cycles_in_runner_and_studies():
    found = cycles(_project_graph())
    assert not found, "import circles (modules that import each other, directly or not): " + \
        "; ".join(", ".join(c) for c in found)


def test_imports_point_down_the_layers():
    bad = layer_violations(_project_graph())
    assert not bad, "imports against the layers (runner/__init__.py): " + \
        "; ".join(f"{a} imports {b}" for a, b in bad)


def test_only_the_entry_point_imports_the_command_line():
    importers = sorted(src for src, targets in _project_graph().items() if "runner.cli" in targets)
    assert importers == ["runner.__main__"], f"runner.cli is imported by {importers}"


def test_the_core_imports_neither_the_runner_nor_the_studies():
    offenders = []
    for path in sorted((ROOT / "fmu_src").rglob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level else [])
            offenders += [f"{path.relative_to(ROOT)}: {n}" for n in names
                          if n.split(".")[0] in ("runner", "studies")]
    assert offenders == []


def test_the_checks_find_a_cycle_a_lazy_import_and_an_upward_import(tmp_path):
    """The checks above can fail: a small tree with a circle (one arrow a lazy import inside a
    function), an upward import and an import of the command line."""
    files = {
        "runner/__init__.py": "",
        "runner/cli.py": "from .cosim import master\n",
        "runner/common/__init__.py": "",
        "runner/cosim/__init__.py": "",
        "runner/cosim/master.py": "from ..common import errors\nfrom . import faults\n",
        "runner/cosim/faults.py": "def f():\n    from ..study.metrics import x\n",
        "runner/common/errors.py": "",
        "runner/study/__init__.py": "",
        "runner/study/metrics.py": "from ..cosim.master import y\n",
        "runner/checks/__init__.py": "",
        "runner/checks/fuzz.py": "def g():\n    from .. import cli\n",
        "studies/a.py": "import b\n",
        "studies/b.py": "def h():\n    import a\n",
    }
    for rel, text in files.items():
        (tmp_path / rel).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / rel).write_text(text)
    graph = import_graph(tmp_path, ["runner"], ["studies"])
    assert graph["runner.cosim.master"] >= {"runner.common.errors", "runner.cosim.faults"}
    assert cycles(graph) == [["runner.cosim.faults", "runner.cosim.master", "runner.study.metrics"],
                             ["studies.a", "studies.b"]]
    assert layer_violations(graph) == [("runner.checks.fuzz", "runner.cli"),
                                       ("runner.cosim.faults", "runner.study"),
                                       ("runner.cosim.faults", "runner.study.metrics")]
