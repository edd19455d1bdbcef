"""dhdyn.text: each escaping function keeps any text inert in its target language, and shows it."""

from __future__ import annotations

import ast
import re
import warnings
from xml.etree import ElementTree as ET

from hypothesis import given
from hypothesis import strategies as st

from dhdyn import text

# any text, with the characters that matter to some target made likely
NASTY = st.text(
    alphabet=st.one_of(
        st.sampled_from(list("*/\"'\\?%<>&-`|$#[](){}\n\r\t\x00\x1b\u2028é日@")),
        st.characters(codec="utf-8"),
    ),
    max_size=40,
)


@given(NASTY)
def test_c_comment_is_one_ascii_line_that_cannot_end_the_comment(s):
    out = text.c_comment(s)
    assert out.isascii() and "\n" not in out and "\r" not in out
    assert "*/" not in out and "/*" not in out and "??" not in out
    assert not out.endswith("*") or "/" not in out  # "*" then the template's " */" is fine


@given(NASTY)
def test_c_string_holds_the_utf8_bytes(s):
    literal = text.c_string(s)
    assert literal.isascii() and literal[0] == literal[-1] == '"' and "??" not in literal
    # a C literal with only \ooo, \", \\ and \? escapes reads back like a Python bytes literal
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        value = ast.literal_eval("b" + literal.replace("\\?", "?"))
    assert value == s.encode("utf-8", "surrogatepass")


@given(NASTY)
def test_python_text_docstring_shows_the_escaped_text(s):
    code = f'"""x {text.python_text(s)} y"""'
    tree = ast.parse(code)  # one string expression, nothing else
    assert len(tree.body) == 1 and isinstance(tree.body[0].value, ast.Constant)
    assert tree.body[0].value.value == f"x {text.escape_unicode(s, ascii_only=False)} y"


@given(NASTY)
def test_matlab_comment_is_one_printable_ascii_line(s):
    out = text.matlab_comment(s)
    assert out.isascii() and out.isprintable()


@given(NASTY)
def test_xml_text_and_comment_parse(s):
    element = ET.Element("robot", name=text.xml_text(s))
    element.append(ET.Comment(f" {text.xml_comment(s)} "))
    ET.SubElement(element, "link").text = text.xml_text(s)
    back = ET.fromstring(ET.tostring(element, encoding="unicode"))
    assert [child.tag for child in back] == ["link"]  # the comment added no element
    assert back.get("name").replace("\r", "").replace("\n", " ") == text.xml_text(s).replace(
        "\r", ""
    ).replace("\n", " ")


@given(NASTY)
def test_markdown_has_no_markup(s):
    out = text.markdown_text(s)
    assert "<" not in out and "\n" not in out
    assert re.search(r"(?<!\\)[`*_\[\]$|]", out) is None
    code = text.markdown_code(s)
    assert "\n" not in code and re.search(r"(?<!\\)\|", code) is None


@given(NASTY)
def test_identifiers_and_file_names_are_plain_and_bounded(s):
    name = text.identifier(s)
    assert re.fullmatch(r"[A-Za-z][A-Za-z0-9_]*", name) and len(name) <= text.IDENTIFIER_MAX
    assert "__" not in name
    component = text.file_component(s)
    assert re.fullmatch(r"[A-Za-z0-9_][A-Za-z0-9._-]*", component)
    assert len(component) <= text.FILE_COMPONENT_MAX


def test_names_that_had_to_change_never_meet():
    # (a plain "a-b" is "a_b" in code, as davinci-xi is davinci_xi: the one meeting allowed)
    assert text.identifier("a-b") == text.identifier("a_b") == "a_b"
    names = ["a b", "a_b", "a.b", "a/b", "a\nb", "ab", "A b", "é", "è", "", "_", "2r"]
    assert len({text.identifier(n) for n in names}) == len(names)
    assert len({text.file_component(n) for n in [*names, "a-b"]}) == len(names) + 1
    assert text.identifier("davinci-xi") == "davinci_xi" and text.identifier("puma560") == "puma560"
    assert text.file_component("davinci-xi") == "davinci-xi"
    assert text.file_component("NUL").startswith("NUL_") and text.file_component("..") != ".."
