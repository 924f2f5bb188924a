"""tests/reference/regenerate.py refuses a dirty working tree unless forced, and records the
commit (on scratch git repositories; the references themselves are never regenerated here)."""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent


def _load():
    spec = importlib.util.spec_from_file_location("reference_regenerate", HERE / "reference" / "regenerate.py")
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module
    spec.loader.exec_module(module)
    return module


regen = _load()


def git(repo: Path, *args: str) -> str:
    return subprocess.run(["git", "-C", str(repo), "-c", "user.name=t", "-c", "user.email=t@example.org",
                           "-c", "commit.gpgsign=false", *args], check=True, capture_output=True,
                          text=True).stdout


@pytest.fixture
def repo(tmp_path: Path) -> Path:
    r = tmp_path / "repo"
    (r / "src" / "pkg").mkdir(parents=True)
    (r / "src" / "pkg" / "model.py").write_text("X = 1\n")
    (r / "tool.py").write_text("print(1)\n")
    (r / ".gitignore").write_text("results/\n*.log\n")
    git(r, "init", "-q")
    git(r, "add", ".")
    git(r, "commit", "-q", "-m", "start")
    return r


def head(repo: Path) -> str:
    return git(repo, "rev-parse", "HEAD").strip()


def test_clean_tree_records_the_commit(repo: Path) -> None:
    assert regen.tree_state(repo) == (head(repo), [])
    assert regen.source_version(repo) == head(repo) and len(head(repo)) == 40


@pytest.mark.parametrize("change, path", [
    (lambda r: (r / "src" / "pkg" / "model.py").write_text("X = 2\n"), "src/pkg/model.py"),   # modified
    (lambda r: (r / "tool.py").unlink(), "tool.py"),                                          # deleted
    (lambda r: ((r / "src" / "new.py").write_text("Y = 1\n"), git(r, "add", "src/new.py")), "src/new.py"),
    (lambda r: (r / "src" / "pkg" / "extra.py").write_text("Z = 1\n"), "src/pkg/extra.py"),   # untracked, tracked dir
    (lambda r: ((r / "src" / "sub").mkdir(), (r / "src" / "sub" / "m.py").write_text("")), "src/sub/m.py"),
    (lambda r: (r / "notes.txt").write_text("top level\n"), "notes.txt"),
    (lambda r: git(r, "mv", "tool.py", "tool2.py"), "tool2.py"),                                # renamed
])
def test_a_dirty_tree_is_refused_unless_forced(repo: Path, change, path: str) -> None:
    change(repo)
    commit, changes = regen.tree_state(repo)
    assert commit == head(repo) and path in changes, changes
    with pytest.raises(SystemExit) as info:
        regen.source_version(repo)
    assert path in str(info.value) and "--force" in str(info.value)
    assert regen.source_version(repo, force=True) == f"{head(repo)}-dirty"


def test_what_does_not_make_the_tree_dirty(repo: Path) -> None:
    """Ignored files, and untracked files inside an untracked top-level directory."""
    (repo / "results").mkdir()
    (repo / "results" / "run.csv").write_text("time\n0\n")
    (repo / "src" / "build.log").write_text("log\n")
    (repo / "scratch" / "deep").mkdir(parents=True)
    (repo / "scratch" / "deep" / "try.py").write_text("")
    assert regen.tree_state(repo) == (head(repo), [])


def test_not_a_repository_is_refused_unless_forced(tmp_path: Path) -> None:
    with pytest.raises(SystemExit, match="--force"):
        regen.source_version(tmp_path)
    assert regen.source_version(tmp_path, force=True) == "unknown"


def test_main_refuses_before_building_or_running_anything(repo: Path, monkeypatch) -> None:
    calls = []

    class Stop(Exception):
        pass

    def runner(*args):
        calls.append(args)
        raise Stop
    monkeypatch.setattr(regen, "ROOT", repo)
    monkeypatch.setattr(regen, "_runner", runner)
    (repo / "tool.py").write_text("print(2)\n")
    with pytest.raises(SystemExit, match="differs from"):
        regen.main(["--out", str(repo / "refs")])
    assert calls == [] and not (repo / "refs").exists()
    with pytest.raises(Stop):                       # forced: it goes on to build the FMUs
        regen.main(["--out", str(repo / "refs"), "--force"])
    assert calls == [("build",)]
