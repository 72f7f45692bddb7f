"""The cross-cutting helpers of the foundations layer, each with one home: run folders bound to their
settings (``resumable``), derived seeds (``seeds``) and ``key=value`` overrides (``overrides``)."""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import pytest

from evograsp.errors import InputError
from evograsp.overrides import parse_overrides, split_assignments
from evograsp.resumable import ResumableFolder, changed_settings
from evograsp.seeds import named_seed, stream_seed


def test_a_folder_resumes_with_its_own_settings_and_refuses_others_naming_them(tmp_path):
    folder = ResumableFolder(tmp_path / "run", "cfg.json", holds="a test run", hint="do it again", ignore=("rounds",))
    folder.check_settings({"a": 1})  # nothing recorded yet: anything goes, and nothing is written
    assert not (tmp_path / "run").exists()
    folder.write_settings({"a": 1, "b": (1, 2), "rounds": 3})
    folder.check_settings({"a": 1, "b": [1, 2], "rounds": 5})  # tuples read back as lists; rounds may change
    folder.check_settings({"a": 1, "b": (1, 2), "new": "x"})  # a setting the record lacks is no difference
    with pytest.raises(InputError, match=r"holds a test run with other settings \(a 1 → 2\): do it again"):
        folder.check_settings({"a": 2, "b": (1, 2)})
    assert changed_settings({"a": 1, "b": 2, "c": 3, "d": 4}, {"a": 0, "b": 0, "c": 0, "d": 0}) == ["a", "b", "c", "d"]
    four = ResumableFolder(tmp_path / "four", "cfg.json")
    four.write_settings({"a": 1, "b": 2, "c": 3, "d": 4})
    with pytest.raises(InputError, match=r"\(a 1 → 0, b 2 → 0, c 3 → 0, …\): resume it with the same options"):
        four.check_settings({"a": 0, "b": 0, "c": 0, "d": 0})


def test_a_folder_reads_its_record_through_the_config_so_a_setting_added_since_compares_as_its_default(tmp_path):
    @dataclass(frozen=True)
    class Cfg:
        a: int = 1
        added: int = 0

    def read(stored):
        return {**vars(Cfg()), **stored}

    (tmp_path / "cfg.json").write_text('{"a": 1}')
    folder = ResumableFolder(tmp_path, "cfg.json", read=read)
    folder.check_settings(vars(Cfg()))
    with pytest.raises(InputError, match="added 0 → 5"):
        folder.check_settings(vars(Cfg(added=5)))
    (tmp_path / "cfg.json").write_text("[1]")
    with pytest.raises(InputError, match="not a settings record"):
        folder.check_settings({})


def test_a_folder_is_held_by_one_lock_while_it_is_worked_in(tmp_path):
    with ResumableFolder(tmp_path / "run", "cfg.json") as folder:
        assert (tmp_path / "run" / ".lock").is_file() and folder._lock.held
    assert not folder._lock.held


def test_derived_seeds_keep_their_pinned_values():
    # every recorded run's grasps follow from these values: the evolution's (SeedSequence) and the data
    # engine's (SHA-256 of "root:proposer:object", 56 bits)
    assert stream_seed(3, 2, 2) == 6976576523560874081 and stream_seed(0, 1, 0) == 5769891174451087230
    expected = int.from_bytes(hashlib.sha256(b"7:model:box").digest()[:7], "little")
    assert named_seed(7, "model", "box") == expected < 2**56
    assert named_seed(7, "model", "box") != named_seed(7, "optimizer", "box") != named_seed(8, "model", "box")
    with pytest.raises(ValueError):
        stream_seed(-1, 0)


def test_overrides_are_read_as_the_type_of_each_default():
    @dataclass(frozen=True)
    class Cfg:
        n: int = 1
        x: float = 0.5
        maybe: float | None = None
        on: bool = False
        name: str = "a"

    got = parse_overrides("n=3,x=2,maybe=none,on=yes,name=b", Cfg())
    assert got == {"n": 3, "x": 2.0, "maybe": None, "on": True, "name": "b"}
    assert parse_overrides("", Cfg()) == {} and parse_overrides("on=0", Cfg()) == {"on": False}
    assert split_assignments("a=1,,b=x=y") == [("a", "1"), ("b", "x=y")]
    for bad, match in (("m=1", "unknown Cfg field 'm'"), ("n=1.5", "field n: '1.5'"), ("n", "expected key=value")):
        with pytest.raises(InputError, match=match):
            parse_overrides(bad, Cfg())
