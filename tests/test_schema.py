"""The strict schema helper: unknown keys with suggestions, typed accessors, dataclass overrides."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from egohtr_rl.errors import InputError
from egohtr_rl.schema import Table, load_json_object, load_toml, override_dataclass


@dataclass(frozen=True)
class Inner:
    gain: float = 1.0


@dataclass(frozen=True)
class Outer:
    inner: Inner = field(default_factory=Inner)
    count: int = 2
    on: bool = True
    sizes: tuple[int, ...] = (4, 4)
    pair: tuple[float, float] = (0.0, 1.0)
    mode: str = "a"


def _err(fn) -> str:
    with pytest.raises(InputError) as e:
        fn()
    return str(e.value)


def test_unknown_key_names_file_key_and_closest_match():
    msg = _err(lambda: Table({"mseh": 1}, "t.toml", "terrain").only(["mesh", "scale"]))
    assert msg.startswith("t.toml: field 'terrain.mseh': unknown key (did you mean `mesh`?)")
    assert "did you mean" not in _err(lambda: Table({"zzz": 1}, "t.toml").only(["mesh"]))


@pytest.mark.parametrize(
    ("value", "kwargs"),
    [
        (True, {}),
        (float("nan"), {}),
        ("1", {}),
        (-1, {"minimum": 0}),
        (0, {"positive": True}),
        (1.5, {"integer": True}),
    ],
)
def test_number_rejects(value, kwargs):
    assert "field 'x'" in _err(lambda: Table({"x": value}, "f.toml").number("x", **kwargs))


def test_accessors_return_defaults_and_values():
    t = Table({"n": 3, "v": [1, 2, 3], "s": "m", "h": "Hips"}, "f.toml")
    assert t.number("n", integer=True) == 3 and t.number("absent", 7) == 7
    assert t.vector("v", 3) == (1.0, 2.0, 3.0) and t.string("s", choices=["m", "cm"]) == "m"
    assert t.names("h", single_ok=True) == ("Hips",)
    assert "required" in _err(lambda: t.string("missing"))
    assert "did you mean `cm`?" in _err(lambda: Table({"u": "cmm"}, "f").string("u", choices=["m", "cm"]))


def test_override_dataclass_checks_each_field_by_type():
    o = override_dataclass(Outer(), Table({"inner": {"gain": 2}, "count": 5, "sizes": [8], "pair": [1, 2]}, "f.toml"))
    assert o == Outer(Inner(2.0), 5, True, (8,), (1.0, 2.0))
    assert isinstance(o.inner.gain, float)
    for raw, needle in [
        ({"inner": {"gian": 1}}, "inner.gian"),
        ({"inner": 3}, "expected a table"),
        ({"count": 2.0}, "expected an integer"),
        ({"on": 1}, "true or false"),
        ({"sizes": []}, "list of integers"),
        ({"pair": [1]}, "list of 2 numbers"),
        ({"mode": 3}, "a string"),
    ]:
        assert needle in _err(lambda: override_dataclass(Outer(), Table(raw, "f.toml")))


def test_files_empty_or_invalid(tmp_path):
    (tmp_path / "e.json").write_text(" \n")
    (tmp_path / "b.toml").write_bytes(b"\xff\xfe\x00")
    assert "empty file" in _err(lambda: load_json_object(tmp_path / "e.json", "run config"))
    assert "not a text file" in _err(lambda: load_toml(tmp_path / "b.toml", "task file"))
    assert "not found" in _err(lambda: load_toml(tmp_path / "none.toml", "task file"))
