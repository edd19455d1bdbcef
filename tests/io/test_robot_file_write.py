"""dhdyn's one robot-file writer (dhdyn.io.robot_file_write): any text in a key or a value
reads back as itself through an independent TOML parser (tomllib), so no text of a source file
or a URDF changes the structure of the written file; what TOML cannot hold is refused."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

import dhdyn
from dhdyn.errors import RobotFileError
from dhdyn.io.robot_file_write import dumps, toml_string, write_toml

# any character a str of Python holds that is a Unicode character (no lone surrogates)
TEXT = st.text(st.characters(exclude_categories=("Cs",)), max_size=30)
HOSTILE = ['x"\n[evil]\nname = "y', "a\\", "\x00\x1f\x7f", "'''", "\u2028\u202e", "]]\n[[joints]]"]


@given(st.dictionaries(TEXT, TEXT, max_size=5), TEXT, TEXT)
def test_any_key_and_string_reads_back_as_itself(table, key, value):
    data = {"name": value, key or "k": [value], "table": table, "joints": [{"name": value}]}
    data["joints"][0][key or "k"] = {"xyz": [1.0], key or "k": value}  # an inline table in a row
    assert tomllib.loads(dumps(data)) == data


@pytest.mark.parametrize("text", HOSTILE)
def test_hostile_text_adds_no_table(text):
    data = {"name": text, "constants": {text: 1.0}, "joints": [{"name": text, "d": text}]}
    written = tomllib.loads(dumps(data))
    assert written == data
    assert sorted(written) == ["constants", "joints", "name"]


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (float("nan"), "cannot write nan"),
        (float("inf"), "cannot write inf"),
        (object(), "cannot write a object"),
        ("\ud800", "lone surrogate U\\+D800"),
    ],
)
def test_what_toml_cannot_hold_is_refused(value, message):
    with pytest.raises(ValueError, match=message):
        dumps({"name": "arm", "x": value})


def test_toml_string_escapes_what_a_basic_string_may_not_hold():
    assert toml_string('a"b\\c\nd\x7f') == '"a\\"b\\\\c\\u000ad\\u007f"'


def test_a_table_of_tables_gets_no_empty_header_and_an_empty_table_keeps_one():
    text = dumps({"limits": {"q1": {"effort": 1.0}}, "constants": {}})
    assert "[limits]\n" not in text and "[limits.q1]" in text and "[constants]" in text
    assert tomllib.loads(text) == {"limits": {"q1": {"effort": 1.0}}, "constants": {}}


def test_write_toml_writes_a_loadable_file(tmp_path):
    data = tomllib.loads(Path(dhdyn.load("planar-2r").model.path).read_text())
    path = write_toml(data, tmp_path / "arm.toml", comment="a test")
    assert path.read_text().startswith("# a test\n")
    again = dhdyn.load(path)
    assert again.parameters == dhdyn.load("planar-2r").parameters
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left beside it


def test_write_toml_refuses_tables_that_do_not_load_and_writes_nothing(tmp_path):
    with pytest.raises(RobotFileError, match=r"arm\.toml: field 'joints': missing \[\[joints"):
        write_toml({"name": "arm", "coordinates": ["q1"]}, tmp_path / "arm.toml")
    assert list(tmp_path.iterdir()) == []


def test_a_comment_of_two_lines_is_refused(tmp_path):
    with pytest.raises(ValueError, match="the comment must be one line"):
        write_toml({"name": "arm"}, tmp_path / "arm.toml", comment="x\n[evil]")
