"""No function in runner/ or fmu_src/ is longer than 80 lines (issue 11).

The length of a function is ``end_lineno - lineno + 1`` of its ``def`` (decorators excluded,
docstring and nested functions included; a nested function is also measured on its own). The
only exceptions are the written-out numeric kernels in ``KERNELS``: hot paths whose inlined
arithmetic is what makes them fast. Each names the test that holds it bit for bit to a readable
version of the same computation.
"""

from __future__ import annotations

import ast
from pathlib import Path
from typing import Dict, Iterator, Tuple

ROOT = Path(__file__).resolve().parents[1]
TREES = ("runner", "fmu_src")
MAX_LINES = 80

#: "<file>::<qualified name>" -> "<test file>::<bit-identity test against the readable version>"
KERNELS: Dict[str, str] = {
    "fmu_src/auvtf/plant.py::locked_roll_rk4": "tests/test_plant.py::test_locked_roll_rk4_is_the_general_rk4",
    "fmu_src/auvtf/plant6dof.py::six_dof_rk4": "tests/test_plant6dof.py::test_written_out_rk4_is_rk4_any",
}


def function_lengths(path: Path, rel: str) -> Iterator[Tuple[str, int]]:
    """("<rel>::<qualified name>", lines) of every function and method in ``path``, nested ones too."""

    def walk(node: ast.AST, prefix: str) -> Iterator[Tuple[str, int]]:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = prefix + child.name
                yield f"{rel}::{name}", child.end_lineno - child.lineno + 1
                yield from walk(child, name + ".")
            elif isinstance(child, ast.ClassDef):
                yield from walk(child, prefix + child.name + ".")
            else:
                yield from walk(child, prefix)

    yield from walk(ast.parse(path.read_text(encoding="utf-8"), str(path)), "")


def all_lengths(root: Path = ROOT) -> Dict[str, int]:
    out: Dict[str, int] = {}
    for tree in TREES:
        for path in sorted((root / tree).rglob("*.py")):
            out.update(function_lengths(path, path.relative_to(root).as_posix()))
    return out


def test_no_function_is_longer_than_80_lines():
    too_long = {name: n for name, n in all_lengths().items() if n > MAX_LINES and name not in KERNELS}
    assert not too_long, "functions longer than %d lines (split them, or list a written-out kernel " \
        "with its bit-identity test in KERNELS): %s" % (
            MAX_LINES, ", ".join(f"{name} ({n})" for name, n in sorted(too_long.items())))


def test_every_listed_kernel_exists_and_has_its_bit_identity_test():
    lengths = all_lengths()
    for kernel, test in KERNELS.items():
        assert kernel in lengths, f"{kernel} is listed in KERNELS but does not exist"
        test_file, test_name = test.split("::")
        names = {n.name for n in ast.walk(ast.parse((ROOT / test_file).read_text(encoding="utf-8")))
                 if isinstance(n, ast.FunctionDef)}
        assert test_name in names, f"{kernel}: its bit-identity test {test} does not exist"


def test_the_measure_counts_def_to_last_line_and_sees_methods_and_nested_functions(tmp_path):
    src = tmp_path / "m.py"
    src.write_text("@decorator\n"
                   "def top():\n"          # lines 2-6
                   "    def inner():\n"    # lines 3-4
                   "        return 1\n"
                   "    x = 2\n"
                   "    return x\n"
                   "class C:\n"
                   "    async def method(self):\n"  # lines 8-9
                   "        pass\n")
    assert dict(function_lengths(src, "m.py")) == {"m.py::top": 5, "m.py::top.inner": 2, "m.py::C.method": 2}
