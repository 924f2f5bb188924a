"""The floor cache (runner/study/floor_cache.py): an entry reads back as the floor it stores, bit
for bit; every input of the floor is part of the key; bad entries and directories do not change
the result."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import replace
from pathlib import Path

import pytest

from auvtf.plant import PlantParams
from auvtf.scenario import paper_scenario
from runner.study import floor, floor_cache
from runner.study.floor_cache import CACHE_ENV, cache_dir, cache_key, cached_floor

S1_SHORT = replace(paper_scenario(1), name="s1short", stop_time=20.0)


def fields(f: floor.Floor) -> dict:
    """Every field, the torque sequences too (they are left out of the dataclass's ==)."""
    return dataclasses.asdict(f)


@pytest.fixture
def cache(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    monkeypatch.setenv(CACHE_ENV, str(tmp_path))
    return tmp_path / "floors"


def no_solver(monkeypatch: pytest.MonkeyPatch) -> None:
    def fail(*args: object, **kwargs: object) -> None:
        raise AssertionError("computed, not read from the cache")
    monkeypatch.setattr(floor, "actuator_floor", fail)


def test_an_entry_reads_back_bit_for_bit(cache: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    computed = cached_floor(S1_SHORT)
    entries = list(cache.glob("*.json"))
    assert len(entries) == 1 and entries[0].stem == cache_key(S1_SHORT, PlantParams(), False)
    no_solver(monkeypatch)
    read = cached_floor(S1_SHORT)
    assert fields(read) == fields(computed)
    assert read.torque == computed.torque and len(read.torque) == S1_SHORT.steps
    assert isinstance(read.manoeuvres[0], floor.Manoeuvre) and read.gap == computed.gap


def test_the_entry_is_the_solver_result(cache: Path) -> None:
    """What the cache hands out equals a fresh computation (not only what it stored)."""
    cached_floor(S1_SHORT)
    assert fields(cached_floor(S1_SHORT)) == fields(floor.actuator_floor.__wrapped__(S1_SHORT))


def test_every_input_is_in_the_key(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    base = cache_key(S1_SHORT, PlantParams(), False)
    assert cache_key(replace(S1_SHORT), PlantParams(), False) == base           # equal inputs, equal key
    others = [cache_key(replace(S1_SHORT, torque_limit=14.0), PlantParams(), False),
              cache_key(replace(S1_SHORT, stop_time=21.0), PlantParams(), False),
              cache_key(replace(S1_SHORT, initial_euler=(0.0, 1e-12, 0.0)), PlantParams(), False),
              cache_key(S1_SHORT, PlantParams(M_qq=-187.0), False),
              cache_key(S1_SHORT, PlantParams(), True)]
    assert len(set(others + [base])) == len(others) + 1
    source = tmp_path / "floor.py"
    source.write_bytes(floor_cache._SOURCES[0].read_bytes() + b"\n# changed\n")
    monkeypatch.setattr(floor_cache, "_SOURCES", (source,) + floor_cache._SOURCES[1:])
    assert cache_key(S1_SHORT, PlantParams(), False) != base                   # the floor's code


def test_a_damaged_entry_is_computed_again_and_replaced(cache: Path) -> None:
    good = cached_floor(S1_SHORT)
    entry = cache / f"{cache_key(S1_SHORT, PlantParams(), False)}.json"
    text = entry.read_text()
    for damaged in (text[: len(text) // 2], "[]", '{"ise": 1.0}'):
        entry.write_text(damaged)
        assert fields(cached_floor(S1_SHORT)) == fields(good)
        assert entry.read_text() == text


def test_off_and_an_unwritable_directory(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    monkeypatch.setenv(CACHE_ENV, "off")
    assert cache_dir() is None
    assert not math.isnan(cached_floor(S1_SHORT).ise) and not list(tmp_path.iterdir())
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv(CACHE_ENV, str(blocker))                # its floors/ cannot be made
    monkeypatch.setattr(floor_cache, "_warned", False)
    assert fields(cached_floor(S1_SHORT)) == fields(floor.actuator_floor(S1_SHORT))
    cached_floor(S1_SHORT)
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and str(blocker) in err[0] and CACHE_ENV in err[0]


def test_default_directory(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.delenv(CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert cache_dir() == tmp_path / "auvtf" / "floors"
    monkeypatch.delenv("XDG_CACHE_HOME")
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    assert cache_dir() == tmp_path / "home" / ".cache" / "auvtf" / "floors"
