"""The README's commands, run in order in a fresh clone, leave ``git status`` clean and no study
file changed after ``compare``.

The clone is of this checkout as it is: ``git clone``, then the working tree's files (tracked and
untracked ones git does not ignore) copied over and committed there, so the test sees the code it
tests. The commands are read from the README (its top block, then "Using it"), run in order with
the clone's code (``PYTHONPATH``), shortened where they take ``--stop-time`` (``run``,
``compare``), ``readme`` writing into a copy of the README outside the clone (its job is to
rewrite a tracked file from full-length results). The prebuilt FMUs and compiled core are copied in
first: the build finds them up to date when the sources are the checkout's committed ones, else
rebuilds.

After each ``compare`` the study's files (``results/`` outside ``results/runs/``) are hashed;
every later command must leave them as they are (the next ``compare`` replaces them, which is its
job). ``validate`` of a shortened study against the full-length reference is refused (exit 2:
the result lacks the reference's later time points); every other command exits 0.
"""
from __future__ import annotations

import hashlib
import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Dict, List, Tuple

import pytest

ROOT = Path(__file__).resolve().parents[1]
STOP_TIME = "20"
SHORTENED = ("run", "compare")


def readme_commands(text: str) -> List[List[str]]:
    """The ``python -m runner`` commands of the README's first code block and its "Using it"
    block, in order, as argument lists (continuation lines joined, comments dropped)."""
    blocks = re.findall(r"```bash\n(.*?)```", text, re.S)
    using = text[text.index("## Using it"):]
    chosen = [blocks[0], re.search(r"```bash\n(.*?)```", using, re.S).group(1)]
    out: List[List[str]] = []
    for block in chosen:
        for line in block.replace("\\\n", " ").splitlines():
            for part in line.split("&&"):
                words = shlex.split(part, comments=True)
                if words[:3] == ["python", "-m", "runner"]:
                    out.append(words[3:])
    return out


def _git(repo: Path, *args: str, env: Dict[str, str] | None = None) -> str:
    return subprocess.run(["git", *args], cwd=repo, capture_output=True, text=True, check=True,
                          env=env).stdout


def fresh_clone(dest: Path) -> Path:
    """A clone of this checkout with its working tree committed (module docstring)."""
    subprocess.run(["git", "clone", "-q", "--no-hardlinks", str(ROOT), str(dest)], check=True,
                   capture_output=True)
    for rel in _git(ROOT, "ls-files", "-z", "-co", "--exclude-standard").split("\0"):
        src = ROOT / rel
        if rel and src.is_file():
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / rel)
    for rel in _git(ROOT, "ls-files", "-z", "--deleted").split("\0"):
        if rel:
            (dest / rel).unlink(missing_ok=True)
    env = dict(os.environ, GIT_AUTHOR_NAME="test", GIT_AUTHOR_EMAIL="test@example.invalid",
               GIT_COMMITTER_NAME="test", GIT_COMMITTER_EMAIL="test@example.invalid")
    _git(dest, "add", "-A", env=env)
    if subprocess.run(["git", "diff", "--cached", "--quiet"], cwd=dest).returncode:
        _git(dest, "commit", "-q", "-m", "the working tree under test", env=env)
    for part in ("fmu", "compiled"):        # the FMUs and the compiled core (reused if current)
        built = ROOT / "build" / part
        if built.is_dir():
            shutil.copytree(built, dest / "build" / part)
    return dest


def study_files(repo: Path) -> Dict[str, str]:
    """SHA-256 of every file of the study in ``results/`` (everything but ``results/runs/``)."""
    out = {}
    for path in sorted((repo / "results").rglob("*")):
        rel = path.relative_to(repo / "results")
        if path.is_file() and rel.parts[0] != "runs":
            out[str(rel)] = hashlib.sha256(path.read_bytes()).hexdigest()
    return out


def adapted(args: List[str], readme_copy: Path) -> Tuple[List[str], str]:
    """A README command as the test runs it, and what its stderr must say if it does not exit 0
    ("" = it must exit 0)."""
    args = list(args)
    if args[0] in SHORTENED:
        args += ["--stop-time", STOP_TIME]
    if args[0] == "readme":
        args += ["--readme", str(readme_copy)]
    return args, ("the result must contain every reference time point" if args[0] == "validate" else "")


def test_readme_commands_parse():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    cmds = readme_commands(text)
    assert cmds[0] == ["compare"] and ["build"] in cmds and ["export-osp", "scenario1", "--out", "osp/"] in cmds
    assert ["run", "scenario2", "--controller", "comparison1", "--set", "controller.K2_y=30"] in cmds
    assert any(c[:2] == ["run", "system.ssp"] for c in cmds) and cmds[-1][0] == "validate"


def test_readme_commands_in_a_fresh_clone_leave_git_status_clean(tmp_path):
    if shutil.which("git") is None:
        pytest.skip("needs git")
    repo = fresh_clone(tmp_path / "clone")
    readme_copy = tmp_path / "README.copy.md"
    shutil.copy(repo / "README.md", readme_copy)
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(repo / "fmu_src"), str(repo)]))
    study: Dict[str, str] = {}
    for args in readme_commands((repo / "README.md").read_text(encoding="utf-8")):
        cmd, refusal = adapted(args, readme_copy)
        proc = subprocess.run([sys.executable, "-m", "runner", *cmd], cwd=repo, env=env, capture_output=True,
                              text=True, timeout=600)
        ok = proc.returncode == 0 or (refusal and proc.returncode == 2 and refusal in proc.stderr)
        assert ok, (cmd, proc.returncode, proc.stdout[-1500:], proc.stderr[-1500:])
        if cmd[0] == "compare":
            study = study_files(repo)
            assert study, "compare wrote no study"
        else:
            assert study_files(repo) == study, f"{cmd} changed a file of the study"
    status = _git(repo, "status", "--porcelain", "--untracked-files=all")
    assert status == "", f"the README's commands left this in the clone:\n{status}"
    assert (repo / "results" / "runs" / "scenario2" / "comparison1.csv").is_file()
    assert (repo / "osp" / "OspSystemStructure.xml").is_file() and (repo / "system.ssp").is_file()
