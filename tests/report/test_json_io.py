"""model.json: written as plain text, reloaded by the safe parser to the same expressions."""

from __future__ import annotations

import json

import numpy as np
import pytest
import sympy as sp

import dhdyn
from dhdyn.report import load_json, write_json
from dhdyn.report.display import SharedForms

TOL = 1e-9


def test_reload_gives_the_same_expressions(polar_derivation, tmp_path):
    path = write_json(polar_derivation, tmp_path / "model.json")
    loaded = load_json(path)
    assert set(loaded.matrices) == set(polar_derivation.matrices)
    for name, matrix in polar_derivation.matrices.items():
        # sympy distributes a number over a sum when reading 981*(a + b), so the reloaded
        # tree may differ from the written one in such products; the expressions are equal
        for a, b in zip(loaded.matrices[name], matrix, strict=True):
            assert sp.expand(a - b) == 0, name
    assert loaded.matrices["B"] == polar_derivation.matrices["B"]  # here structurally equal
    assert [str(s) for s in loaded.coordinates] == ["theta1", "d2"]
    assert [str(s) for s in loaded.rates] == ["theta1_d", "d2_d"]
    assert loaded.constant_values["l1"] == 0.2
    assert loaded.gravity == (0.0, -9.81, 0.0)
    assert {str(s) for s in loaded.constants} == set(dhdyn.load("polar").constants)


def test_reload_through_subexpressions(planar_derivation, tmp_path, monkeypatch):
    """Large entries go through x_k; reloading puts them back (equal to the raw derivation)."""
    monkeypatch.setattr("dhdyn.report.display.INLINE_NODES", 5)
    entries = [e for m in planar_derivation.matrices.values() for e in m]
    shared = SharedForms(entries, {"q1", "q2"})
    assert shared.subexpressions
    derivation = type(planar_derivation)(**{**planar_derivation.__dict__, "shared": shared})
    loaded = load_json(write_json(derivation, tmp_path / "model.json"))
    assert loaded.subexpressions
    for name, matrix in planar_derivation.matrices.items():
        diff = (loaded.matrices[name] - matrix).applyfunc(sp.expand)
        assert diff == sp.zeros(*matrix.shape), name


def test_written_file_is_deterministic(polar_derivation, tmp_path):
    a = write_json(polar_derivation, tmp_path / "a.json").read_bytes()
    b = write_json(polar_derivation, tmp_path / "b.json").read_bytes()
    assert a == b
    assert b"do not edit" in a


def _doc(polar_derivation, tmp_path):
    path = write_json(polar_derivation, tmp_path / "model.json")
    return path, json.loads(path.read_text())


@pytest.mark.parametrize(
    "text",
    [
        "__import__('os').system('touch /tmp/dhdyn-pwned')",
        "theta1.__class__",
        "(lambda: 1)()",
        "[theta1][0]",
        "exec('1')",
        "-" * 200_000 + "theta1",
    ],
)
def test_malicious_expression_is_rejected(polar_derivation, tmp_path, text):
    path, doc = _doc(polar_derivation, tmp_path)
    doc["matrices"]["B"]["entries"][0] = text
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"matrices\.B\[0\]: .*(not allowed|nested too deeply)"):
        load_json(path)


def test_malicious_subexpression_is_rejected(polar_derivation, tmp_path):
    path, doc = _doc(polar_derivation, tmp_path)
    doc["subexpressions"] = [["x0", "eval('2')"]]
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=r"subexpressions\[0\].*not allowed"):
        load_json(path)


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda d: d.update(format="other"), "not a dhdyn derivation"),
        (lambda d: d.pop("symbols"), "missing or malformed field"),
        (lambda d: d["matrices"]["B"].update(shape=[3, 3]), "has 4 entries for shape 3x3"),
        (lambda d: d["matrices"]["g"].pop("shape"), r"matrices\.g needs a shape"),
        (lambda d: d["symbols"].update(constants=["not a name"]), "not a valid symbol name"),
        (lambda d: d.update(subexpressions=[["theta1", "1"]]), "already a symbol"),
        (lambda d: d["matrices"]["B"]["entries"].__setitem__(1, 3), "must be an expression string"),
        (lambda d: d["matrices"]["B"]["entries"].__setitem__(1, "unknown_name"), "unknown name"),
    ],
)
def test_malformed_file_is_rejected(polar_derivation, tmp_path, change, message):
    path, doc = _doc(polar_derivation, tmp_path)
    change(doc)
    path.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match=message):
        load_json(path)


def test_not_json_is_rejected(tmp_path):
    path = tmp_path / "model.json"
    path.write_text("{not json")
    with pytest.raises(ValueError, match="not valid JSON"):
        load_json(path)


def test_reloaded_mass_matrix_matches_numeric_dynamics(planar_derivation, tmp_path, rng):
    """Reloaded B, with the file's constant values, equals the numeric Newton-Euler B(q)."""
    loaded = load_json(write_json(planar_derivation, tmp_path / "model.json"))
    robot = dhdyn.load("planar-2r")
    values = {s: loaded.constant_values[str(s)] for s in loaded.constants}
    for q in rng.uniform(-np.pi, np.pi, (3, robot.dof)):
        point = {**values, **dict(zip(loaded.coordinates, q, strict=True))}
        B = np.array(loaded.matrices["B"].xreplace(point), dtype=float)
        assert np.allclose(B, robot.mass_matrix(q), atol=TOL)
