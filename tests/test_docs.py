"""The documentation travels with the repository and cannot go stale unnoticed.

- No tracked file (outside ``.ci/``) points outside the repository: to the private design
  notes or to a ``shared`` directory beside the clone.
- Every ``docs/<name>.md`` that a file mentions exists, every relative link between the docs
  resolves, and every cited section (``docs/<name>.md, "Heading"``) is a heading of that page.
- The generated tables of ``docs/interface.md`` ("Variables") match the built FMUs'
  modelDescription, and its hand-written tables of result columns, JSON keys and commands match
  the code, as does the metrics table of ``docs/model.md``.

After an intended change of an FMU's variables, rewrite the generated tables with

    python tests/test_docs.py --write
"""

from __future__ import annotations

import difflib
import re
import subprocess
import sys
from pathlib import Path
from typing import Dict, Iterable, List, Sequence, Tuple

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
INTERFACE = DOCS / "interface.md"
FMU_DIR = ROOT / "build" / "fmu"

# Spelled in pieces so that this file does not contain what it looks for.
FORBIDDEN = ("../" + "shared", "shared" + "/design", "model-and-" + "control.md",
             "fmi-" + "contract.md", "style-" + "examples.md")

PLANT = "AuvPlant"
CONTROLLERS = ("TransverseFuzzyController", "QuatTransverseController", "ObserverAuxController")
OTHERS = ("TorqueSaturation", "ScenarioSignals")

DOC_PATH = re.compile(r"docs/([A-Za-z0-9_.-]+\.md)")
LINK = re.compile(r"\]\(([A-Za-z0-9_./-]+\.md)(#[^)]*)?\)")
CITATION = re.compile(r"docs/([A-Za-z0-9_.-]+\.md),\s*\"([^\"\n]+)\"")
DOC_CITATION = re.compile(r"\[[A-Za-z0-9_.-]+\.md\]\(([A-Za-z0-9_.-]+\.md)\),\s*\"([^\"\n]+)\"")
LOCAL_CITATION = re.compile(r"(?<![\w)])\"([^\"\n]+)\" below")


# --------------------------------------------------------------------------- helpers

def tracked_files() -> List[Path]:
    """The files git tracks, outside ``.ci/`` (skip the test outside a git checkout)."""
    try:
        out = subprocess.run(["git", "ls-files", "-z"], cwd=ROOT, capture_output=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        pytest.skip("not a git checkout")
    names = [n for n in out.decode("utf-8").split("\0") if n and not n.startswith(".ci/")]
    return [ROOT / n for n in names if (ROOT / n).is_file()]


def text_files() -> Iterable[Tuple[Path, str]]:
    """(path, text) of every tracked UTF-8 text file."""
    for path in tracked_files():
        data = path.read_bytes()
        if b"\0" in data:
            continue
        try:
            yield path, data.decode("utf-8")
        except UnicodeDecodeError:
            continue


def headings(path: Path) -> List[str]:
    """The Markdown headings of a page (text after the #s, outside code blocks); a heading that
    ends in a parenthetical remark, ``Parameters (checked at ...)``, may also be cited without it."""
    out, fenced = [], False
    for line in path.read_text(encoding="utf-8").splitlines():
        if line.startswith("```"):
            fenced = not fenced
        elif not fenced and re.match(r"#{1,6} ", line):
            heading = line.lstrip("#").strip()
            out.append(heading)
            short = re.sub(r"\s+\([^()]*\)$", "", heading)
            if short != heading:
                out.append(short)
    return out


def test_a_heading_is_cited_with_or_without_its_remark(tmp_path):
    page = tmp_path / "page.md"
    page.write_text("# Title\n## FMU state (canGetAndSetFMUstate)\n```\n# not a heading\n```\n")
    assert headings(page) == ["Title", "FMU state (canGetAndSetFMUstate)", "FMU state"]


def _span(text: str, name: str) -> Tuple[int, int]:
    begin, end = f"<!-- begin: {name} -->\n", f"<!-- end: {name} -->"
    i, j = text.find(begin), text.find(end)
    assert i >= 0 and j >= i + len(begin), f"markers {begin.strip()} ... {end} missing"
    return i + len(begin), j


def marked(text: str, name: str) -> str:
    """The text between ``<!-- begin: name -->`` and ``<!-- end: name -->``."""
    i, j = _span(text, name)
    return text[i:j]


def first_column(table: str) -> List[str]:
    """The backticked names in the first column of a Markdown table (header and rule skipped)."""
    names = []
    for line in table.splitlines()[2:]:
        cell = re.split(r"(?<!\\)\|", line)[1].strip() if line.startswith("|") else ""
        m = re.match(r"`([^`]+)`", cell)
        if m:
            names.append(m.group(1))
    return names


def _cell(text: str) -> str:
    return " ".join(str(text).split()).replace("|", "\\|")


def _sentence(text: str) -> str:
    text = _cell(text)
    return text if text.endswith(".") else text + "."


# --------------------------------------------------------------------------- generated tables

def _row(v) -> str:
    unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None) or ""
    start = v.start if v.causality in ("input", "parameter") and v.start is not None else ""
    start = f"`{_cell(start)}`" if start != "" else ""
    return (f"| `{v.name}` | {v.causality} | {v.variability} | {v.type} | {unit} | {start} "
            f"| {_cell(v.description or '')} |")


HEADER = ("| name | causality | variability | type | unit | start | description |\n"
          "|---|---|---|---|---|---|---|\n")


def variables_section(fmu_dir: Path = FMU_DIR) -> str:
    """The "Variables" tables, from the modelDescription of the FMUs in ``fmu_dir``."""
    from fmpy import read_model_description

    md = {name: read_model_description(str(fmu_dir / f"{name}.fmu")) for name in (PLANT,) + CONTROLLERS + OTHERS}
    rows = {name: [_row(v) for v in m.modelVariables] for name, m in md.items()}
    common = [r for r in rows[CONTROLLERS[0]] if all(r in rows[c] for c in CONTROLLERS[1:])]
    parts = [f"### {PLANT}.fmu\n\n{_cell(md[PLANT].description)}\n\n" + HEADER + "\n".join(rows[PLANT]) + "\n"]
    parts.append("### Every controller\n\nThe variables that `" + "`, `".join(f"{c}.fmu" for c in CONTROLLERS)
                 + "` all declare alike (names, units, start values).\n\n" + HEADER + "\n".join(common) + "\n")
    for name in CONTROLLERS:
        own = [r for r in rows[name] if r not in common]
        parts.append(f"### {name}.fmu\n\n{_sentence(md[name].description)} Besides the variables of "
                     "every controller:\n\n" + HEADER + "\n".join(own) + "\n")
    for name in OTHERS:
        parts.append(f"### {name}.fmu\n\n{_cell(md[name].description)}\n\n" + HEADER + "\n".join(rows[name]) + "\n")
    return "\n" + "\n".join(parts) + "\n"


def write_variables_section(path: Path = INTERFACE, fmu_dir: Path = FMU_DIR) -> bool:
    """Rewrite the generated section of ``path``; True if it changed."""
    text = path.read_text(encoding="utf-8")
    i, j = _span(text, "variables")
    new = variables_section(fmu_dir)
    if text[i:j] == new:
        return False
    path.write_text(text[:i] + new + text[j:], encoding="utf-8")
    return True


# --------------------------------------------------------------------------- tests: self-contained

def test_no_tracked_file_points_outside_the_repository():
    hits = [f"{path.relative_to(ROOT)}:{n}: {line.strip()}"
            for path, text in text_files()
            for n, line in enumerate(text.splitlines(), start=1)
            if any(word in line for word in FORBIDDEN)]
    assert not hits, "references outside the repository (document it in docs/ instead):\n" + "\n".join(hits)


def test_every_mentioned_doc_exists():
    missing = []
    for path, text in text_files():
        for m in DOC_PATH.finditer(text):
            if not (DOCS / m.group(1)).is_file():
                missing.append(f"{path.relative_to(ROOT)}: docs/{m.group(1)}")
        if path.suffix == ".md":
            for m in LINK.finditer(text):
                target = m.group(1)
                if target.startswith(("http:", "https:")):
                    continue
                if not (path.parent / target).resolve().is_file():
                    missing.append(f"{path.relative_to(ROOT)}: link {target}")
    assert not missing, "missing documentation files:\n" + "\n".join(missing)


def test_every_cited_section_exists():
    """``docs/<name>.md, "Heading"`` (and ``[name.md](name.md), "Heading"`` inside docs/) name a
    heading of that page, and a doc's ``"Heading" below`` names one of its own."""
    wrong = []
    for path, text in text_files():
        cites = [(DOCS / m.group(1), m.group(2)) for m in CITATION.finditer(text)]
        if path.parent == DOCS:
            cites += [(DOCS / m.group(1), m.group(2)) for m in DOC_CITATION.finditer(text)]
            cites += [(path, m.group(1)) for m in LOCAL_CITATION.finditer(text)]
        for doc, section in cites:
            if doc.is_file() and section not in headings(doc):
                wrong.append(f"{path.relative_to(ROOT)}: {doc.name}, \"{section}\"")
    assert not wrong, "cited sections that are not headings of the page:\n" + "\n".join(wrong)


def test_doc_tables_have_as_many_cells_in_every_row_as_in_their_header():
    """A ``|`` inside a cell (also inside backticks) must be escaped as ``\\|``, or the row splits."""
    wrong = []
    for path in sorted(DOCS.glob("*.md")):
        cells = None
        for n, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
            if not line.startswith("|"):
                cells = None
                continue
            count = len(re.findall(r"(?<!\\)\|", line))
            if cells is None:
                cells = count
            elif count != cells:
                wrong.append(f"{path.relative_to(ROOT)}:{n}: {count - 1} cells, the header has {cells - 1}")
    assert not wrong, "malformed table rows:\n" + "\n".join(wrong)


# --------------------------------------------------------------------------- tests: against the code

def test_variable_tables_match_the_fmus():
    for name in (PLANT,) + CONTROLLERS + OTHERS:
        assert (FMU_DIR / f"{name}.fmu").is_file(), f"{name}.fmu not built (python -m runner build)"
    text = INTERFACE.read_text(encoding="utf-8")
    old, new = marked(text, "variables"), variables_section()
    diff = "\n".join(difflib.unified_diff(old.splitlines(), new.splitlines(), "docs/interface.md",
                                          "the FMUs", lineterm="", n=0))
    assert old == new, ("docs/interface.md, \"Variables\", differs from the FMUs' modelDescription; "
                        "after an intended change run `python tests/test_docs.py --write`:\n" + diff[:4000])


def test_runner_signal_table_lists_the_runner_columns():
    from auvtf.closed_loop import RUNNER_SIGNALS
    from runner.cosim.faults import FAULT_COLUMN

    documented = first_column(marked(INTERFACE.read_text(encoding="utf-8"), "runner-signals"))
    assert documented == [f"runner.{n}" for n in RUNNER_SIGNALS] + [FAULT_COLUMN]


def test_json_table_lists_every_key_of_a_result_json():
    import numpy as np

    from auvtf.scenario import paper_scenario
    from runner.cosim import results
    from runner.cosim.master import RunResult

    result = RunResult(scenario=paper_scenario(1), controller="proposed", algorithm="gauss-seidel",
                       names=("time",), data=np.zeros((2, 1)), parameters={}, overrides={}, fmus={},
                       wall_time=0.0, loop_time=0.0)
    keys = list(results.metadata(result, "proposed.csv"))
    result.partial = {"reason": "test"}
    assert "partial" in results.metadata(result, "proposed.csv")
    documented = first_column(marked(INTERFACE.read_text(encoding="utf-8"), "result-json"))
    assert documented == keys + ["faults", "partial"]


def test_command_table_lists_every_command():
    from runner.cli import COMMANDS

    documented = [name.split()[0] for name in first_column(marked(INTERFACE.read_text(encoding="utf-8"), "commands"))]
    assert documented == list(COMMANDS)


def test_metrics_table_lists_every_indicator_with_its_unit():
    from dataclasses import fields

    from runner.study.metrics import RunMetrics

    table = marked((DOCS / "model.md").read_text(encoding="utf-8"), "run-metrics")
    units = {}
    for line in table.splitlines()[2:]:
        cells = [c.strip() for c in re.split(r"(?<!\\)\|", line.strip())[1:-1]]
        units[cells[0].strip("`")] = cells[1]
    assert list(units) == [f.name for f in fields(RunMetrics)]
    assert units == {f.name: f.metadata["unit"] for f in fields(RunMetrics)}


# --------------------------------------------------------------------------- command line

def main(argv: Sequence[str]) -> int:
    """``--write``: build the FMUs if needed and rewrite the generated tables of docs/interface.md."""
    if list(argv) != ["--write"]:
        print(__doc__)
        return 2
    for p in (ROOT / "fmu_src", ROOT):
        if str(p) not in sys.path:
            sys.path.insert(0, str(p))
    from build_fmu import build_all

    build_all(log=None)
    changed = write_variables_section()
    print(f"{INTERFACE.relative_to(ROOT)}: {'rewritten' if changed else 'up to date'}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
