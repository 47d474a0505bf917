import math
import os

import pytest

from fapa import checks
from fapa.errors import InputError, SceneError


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "1", True, None, [1.0]])
def test_a_number_must_be_a_finite_int_or_float(value):
    with pytest.raises(InputError, match="f: expected a finite number"):
        checks.number(value, "f")


def test_a_number_is_checked_against_its_range():
    assert checks.number(2, "f", 0.0, 2.0) == 2.0
    assert checks.number(0.0, "f", 0.0, 1.0) == 0.0
    with pytest.raises(InputError, match=r"f: must be in \(0, 1\], got 0"):
        checks.number(0.0, "f", 0.0, 1.0, lo_open=True)
    with pytest.raises(SceneError, match=r"f: must be in \[-1, 1\], got 1.5"):
        checks.number(1.5, "f", -1.0, 1.0, error=SceneError)


def test_an_integer_refuses_floats_and_bools():
    assert checks.integer(3, "n", 1, 5) == 3
    for v in (3.0, True, "3"):
        with pytest.raises(InputError, match="n: expected an integer"):
            checks.integer(v, "n")
    with pytest.raises(InputError, match=r"n: must be in \[1, 5\], got 6"):
        checks.integer(6, "n", 1, 5)


def test_a_file_that_is_not_utf8_or_toml_names_the_file(tmp_path):
    (tmp_path / "a.toml").write_bytes(b"x = 1\n\xff")
    with pytest.raises(InputError, match=r"'.*a.toml': not UTF-8 text \(byte 6: 0xff\)"):
        checks.read_toml(tmp_path / "a.toml", "scene file")
    (tmp_path / "b.toml").write_text("x = [")
    with pytest.raises(InputError, match="b.toml: not valid TOML"):
        checks.read_toml(tmp_path / "b.toml", "scene file")
    with pytest.raises(InputError, match="is a folder, not a file"):
        checks.read_toml(tmp_path, "scene file")
    with pytest.raises(InputError, match="does not exist"):
        checks.read_toml(tmp_path / "c.toml", "scene file")


def test_outputs_are_checked_writable_and_distinct_without_writing(tmp_path):
    (tmp_path / "in.toml").write_text("x = 1")
    (tmp_path / "file").write_text("x")
    checks.check_paths({"--a": tmp_path / "new" / "deeper" / "a.json"}, {})
    assert sorted(os.listdir(tmp_path)) == ["file", "in.toml"]  # nothing created
    bad = [
        ({"--a": tmp_path}, "is a folder"),
        ({"--a": tmp_path / "file" / "x"}, "is not a folder"),
        ({"--a": tmp_path / ("n" * 201)}, "longer than 200 bytes"),
        (
            {"--a": tmp_path / "o", "--b": tmp_path / "x" / ".." / "o"},
            "--b .* is the same file as --a",
        ),
        ({"--a": tmp_path / "in.toml"}, "same file as the scene"),
    ]
    for outputs, message in bad:
        with pytest.raises(InputError, match=message):
            checks.check_paths(outputs, {"the scene": tmp_path / "in.toml"})


def test_a_long_path_is_shortened_in_messages():
    assert len(checks.show("a" * 500)) < 90


def test_a_field_is_a_number_in_its_range_or_its_default():
    ranges = {"t": (0.0, 1.0, True)}
    assert checks.field({"t": 0.5}, "t", "w", ranges) == 0.5
    assert checks.field({}, "t", "w", ranges, default=0.25) == 0.25
    with pytest.raises(SceneError, match="w: missing field 't'"):
        checks.field({}, "t", "w", ranges, SceneError)
    with pytest.raises(SceneError, match=r"w.t: must be in \(0, 1\], got 0"):
        checks.field({"t": 0.0}, "t", "w", ranges, SceneError)


def test_an_array_of_tables_names_the_entry_that_is_not_a_table_or_has_an_unknown_field():
    fields = {"a"}
    assert list(checks.tables([{"a": 1}, {}], "w", fields)) == [("w[0]", {"a": 1}), ("w[1]", {})]
    with pytest.raises(SceneError, match=r"w\[1\]: expected a table"):
        list(checks.tables([{}, 3], "w", fields, SceneError))
    with pytest.raises(SceneError, match=r"w\[0\]: unknown field\(s\) 'b'; valid fields: a"):
        list(checks.tables([{"b": 1}], "w", fields, SceneError))
