"""The on-disk cache of timetables (essize.disk_cache, profiles.timetable_cached): what it
reads back equals what is computed, a changed input or code misses, an unreadable,
truncated or foreign entry is ignored and rewritten, and ESSIZE_CACHE=0 / --no-cache
neither reads nor writes."""

from __future__ import annotations

import pickle

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from essize import disk_cache, profiles, session
from essize.cli import app
from essize.config import load_study, study_with, validate_study
from essize.session import Session
from essize.timetable import timetable
from tests.helpers_line import EXAMPLE, three_station_data


@pytest.fixture
def on_disk(tmp_path, monkeypatch):
    """The cache on, in a fresh folder, with no timetable kept in this process."""
    monkeypatch.setenv("ESSIZE_CACHE", "1")
    monkeypatch.setenv("ESSIZE_CACHE_DIR", str(tmp_path / "cache"))
    monkeypatch.setattr(session.current(), "timetables", Session().timetables)
    return tmp_path / "cache"


@pytest.fixture
def calls(monkeypatch):
    """How often the timetable is really computed."""
    count = [0]

    def counted(study):
        count[0] += 1
        return timetable(study)

    monkeypatch.setattr(profiles, "timetable", counted)
    return count


def small(**changes):
    data = three_station_data()
    return study_with(validate_study(data), changes) if changes else validate_study(data)


def entries(folder):
    return sorted(folder.glob("*.pickle"))


def fresh_process():
    """What a new process sees: nothing kept in memory."""
    session.current().timetables.clear()


def assert_same(a, b):
    assert list(a.fleets) == list(b.fleets)
    for name in a.fleets:
        fa, fb = a.fleets[name], b.fleets[name]
        assert (fa.name, fa.dt_s, fa.trains, fa.periodic) == \
            (fb.name, fb.dt_s, fb.trains, fb.periodic)
        for attr in ("t_s", "km", "v_mps", "mass_t", "direction", "p_mech_kw", "p_elec_kw",
                     "p_friction_kw"):
            np.testing.assert_array_equal(getattr(fa, attr), getattr(fb, attr))
    for frame in ("interstations", "stations", "periods"):
        pd.testing.assert_frame_equal(getattr(a, frame), getattr(b, frame))
    np.testing.assert_array_equal(a.runs.v_mps, b.runs.v_mps)
    assert a.to_dict() == b.to_dict()


def test_read_back_equals_computed(on_disk, calls):
    study = small()
    first = profiles.timetable_cached(study)
    assert calls[0] == 1
    assert len(entries(on_disk)) == 1
    fresh_process()
    again = profiles.timetable_cached(study)
    assert calls[0] == 1                               # read, not computed
    assert again is not first
    assert again.study is study
    assert_same(again, first)
    assert_same(again, timetable(study))


def test_read_back_carries_the_study_asked_about(on_disk, calls):
    study = small()
    profiles.timetable_cached(study)
    fresh_process()
    renamed = study_with(study, {"name": "another name"})  # not an input of the timetable
    got = profiles.timetable_cached(renamed)
    assert calls[0] == 1
    assert got.study is renamed


def test_changed_input_misses(on_disk, calls):
    profiles.timetable_cached(small())
    fresh_process()
    heavier = small(**{"timetable.periods.0.load_factor": 0.9})
    got = profiles.timetable_cached(heavier)
    assert calls[0] == 2
    assert len(entries(on_disk)) == 2
    assert_same(got, timetable(heavier))


def test_changed_code_misses(on_disk, monkeypatch):
    key = disk_cache.key_of("timetable", "{}", profiles.TIMETABLE_MODULES)
    monkeypatch.setattr(disk_cache, "code_digest", lambda modules: "edited source")
    assert disk_cache.key_of("timetable", "{}", profiles.TIMETABLE_MODULES) != key
    assert disk_cache.key_of("timetable", "{}", ("timetable",)) != key


@pytest.mark.parametrize("damage", ["garbage", "truncated", "foreign key", "not a tuple",
                                    "empty"])
def test_unreadable_or_foreign_entry_is_ignored_and_rewritten(on_disk, calls, damage):
    study = small()
    first = profiles.timetable_cached(study)
    (path,) = entries(on_disk)
    good = path.read_bytes()
    if damage == "garbage":
        path.write_bytes(b"\x00not a pickle at all" * 10)
    elif damage == "truncated":
        path.write_bytes(good[: len(good) // 2])
    elif damage == "foreign key":
        magic, _key, value = pickle.loads(good)
        path.write_bytes(pickle.dumps((magic, "0" * 64, value)))
    elif damage == "not a tuple":
        path.write_bytes(pickle.dumps({"something": "else"}))
    else:
        path.write_bytes(b"")
    fresh_process()
    got = profiles.timetable_cached(study)
    assert calls[0] == 2                                # computed again
    assert_same(got, first)
    assert path.read_bytes() != b""
    assert pickle.loads(path.read_bytes())[1] == \
        pickle.loads(good)[1]
    fresh_process()
    profiles.timetable_cached(study)
    assert calls[0] == 2                                # and read back from now on


def test_off_neither_reads_nor_writes(on_disk, calls, monkeypatch):
    monkeypatch.setenv("ESSIZE_CACHE", "0")
    profiles.timetable_cached(small())
    assert not on_disk.exists() or not entries(on_disk)
    monkeypatch.setenv("ESSIZE_CACHE", "1")
    fresh_process()
    profiles.timetable_cached(small())                  # written now
    monkeypatch.setenv("ESSIZE_CACHE", "0")
    fresh_process()
    profiles.timetable_cached(small())
    assert calls[0] == 3                                # not read while off


def test_no_cache_flag(on_disk, monkeypatch):
    monkeypatch.setenv("ESSIZE_WORKERS", "1")
    res = CliRunner().invoke(app, ["--no-cache", "profile", str(EXAMPLE), "--set",
                                   "scenarios=null", "--set",
                                   "timetable.periods=[{name: am, start_hhmm: '07:00', "
                                   "end_hhmm: '09:00', headway_s: 300, load_factor: 0.5}]",
                                   "--json"])
    assert res.exit_code == 0, res.output
    assert not on_disk.exists() or not entries(on_disk)


def test_unwritable_folder_only_computes(tmp_path, monkeypatch, calls):
    blocker = tmp_path / "a file"
    blocker.write_text("not a folder")
    monkeypatch.setenv("ESSIZE_CACHE", "1")
    monkeypatch.setenv("ESSIZE_CACHE_DIR", str(blocker / "cache"))
    monkeypatch.setattr(session.current(), "timetables", Session().timetables)
    got = profiles.timetable_cached(small())
    assert calls[0] == 1
    assert_same(got, timetable(small()))


def test_written_atomically_and_bounded(on_disk):
    for i in range(4):
        assert disk_cache.store("thing", f"{i:064d}", np.zeros(1000 + i)) is not None
    assert not list(on_disk.glob("*.tmp"))             # no temporary file left
    np.testing.assert_array_equal(disk_cache.load("thing", f"{2:064d}"), np.zeros(1002))
    size = entries(on_disk)[0].stat().st_size
    disk_cache._trim(on_disk, max_bytes=2 * size + size // 2)
    assert len(entries(on_disk)) == 2


def test_the_example_read_back_equals_computed(on_disk, calls):
    study = load_study(EXAMPLE)
    first = profiles.timetable_cached(study)
    fresh_process()
    again = profiles.timetable_cached(study)
    assert calls[0] == 1
    assert_same(again, first)
