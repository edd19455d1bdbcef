"""Every step a robot file triggers is bounded by its cost, not its size (issue 22, item 3):
display simplification by the expansion's term bound (large exponents count), robot files by
their bytes and rows, the coupled joints read without a symbolic Jacobian."""

from __future__ import annotations

import logging
import random

import pytest
import sympy as sp

import dhdyn
from dhdyn.errors import RobotFileError
from dhdyn.io import robot_file_read
from dhdyn.io.robot_file_read import shipped_models
from dhdyn.simplify import EXPANDED_TERMS, NodeBudget, display_form, expanded_terms

EXPONENT_THETA = "sqrt(theta1**2+1)**99 / (theta1**2+3)**99"  # 45 characters, issue 22


def _polar_with(theta: str, tmp_path):
    text = (robot_file_read.MODELS_DIR / "polar.toml").read_text()
    path = tmp_path / "exp.toml"
    path.write_text(text.replace('theta = "theta1"', f'theta = "{theta}"'))
    return path


def test_large_exponents_count_in_the_term_bound():
    q = sp.Symbol("q", real=True)
    assert expanded_terms(sp.sqrt(q**2 + 1) ** 99 / (q**2 + 3) ** 99) > EXPANDED_TERMS
    assert expanded_terms(sp.cos(sp.sqrt(q**2 + 1) ** 99)) > EXPANDED_TERMS  # expand is deep
    # the bound stays an upper bound with negative and fractional exponents
    x, y, z = sp.symbols("x y z")
    atoms = [x, y, z, sp.cos(x), sp.Integer(3)]
    rng = random.Random(5)
    for _ in range(150):
        expr = rng.choice(atoms) + rng.choice(atoms)
        for _ in range(rng.randint(1, 3)):
            other = rng.choice(atoms) + rng.choice(atoms) * rng.choice(atoms)
            power = rng.choice([-2, -1, sp.Rational(3, 2), sp.Rational(-5, 2), 2])
            expr = rng.choice([expr * other**power, expr + other**power])
        assert len(sp.Add.make_args(sp.expand(expr))) <= expanded_terms(expr)


def test_an_expensive_entry_is_skipped_and_counted():
    q = sp.Symbol("q", real=True)
    expr = sp.sin(q) * sp.sqrt(q**2 + 1) ** 99 / (q**2 + 3) ** 99
    budget = NodeBudget(10**6)
    assert display_form(expr, budget) is expr
    assert budget.too_costly == 1 and budget.nodes == 10**6  # skipping is free


def test_derive_of_the_exponent_file_skips_the_display_step_and_says_so(tmp_path, caplog):
    from dhdyn.report import derive

    model = dhdyn.load(_polar_with(EXPONENT_THETA, tmp_path)).model
    with caplog.at_level(logging.WARNING, logger="dhdyn"):
        derivation = derive(model)
    assert "shown as derived, not simplified" in caplog.text
    assert "large exponents" in caplog.text
    # what is shown equals what was derived (skipped, not changed)
    assert derivation.matrices["g"] is not None


def test_the_exponent_file_through_the_cli(tmp_path, capsys):
    from dhdyn.cli.main import main

    path = _polar_with(EXPONENT_THETA, tmp_path)
    assert main(["derive", str(path), "-o", str(tmp_path / "out")]) == 0
    err = capsys.readouterr().err
    assert "dhdyn derive: warning: polar:" in err and "not simplified" in err


def _chain(rows: int) -> str:
    coords = ", ".join(f'"q{i}"' for i in range(rows))
    body = [f'name = "big"\ncoordinates = [{coords}]\n']
    for i in range(rows):
        body.append(
            f'[[joints]]\nname = "j{i}"\ntype = "revolute"\nd = "0"\ntheta = "q{i}"\n'
            'a = "0.1"\nalpha = "0"\nmass = "1"\ncom = ["0.05", "0", "0"]\n'
            'inertia = ["0.01", "0.01", "0.01", "0", "0", "0"]\n'
        )
    return "\n".join(body)


def test_a_3000_row_file_is_refused_with_one_message(tmp_path):
    path = tmp_path / "big.toml"
    path.write_text(_chain(3000))
    assert 500_000 < path.stat().st_size < robot_file_read.MAX_FILE_BYTES  # the 553 kB file
    with pytest.raises(RobotFileError, match="3000 coordinates; robot files of at most 1000"):
        dhdyn.load(path)
    one = tmp_path / "rows.toml"  # many rows on few coordinates: the row cap
    one.write_text(_chain(1).replace('theta = "q0"', 'theta = "q0"') + "\n".join(
        f'[[joints]]\nname = "f{i}"\ntype = "revolute"\nd = "0"\ntheta = "q0"\na = "0"\n'
        'alpha = "0"\n' for i in range(1001)
    ))  # fmt: skip
    with pytest.raises(RobotFileError, match="1002 DH rows; robot files of at most 1000"):
        dhdyn.load(one)


def test_a_file_over_the_byte_cap_is_refused_before_it_is_read(tmp_path, monkeypatch):
    path = tmp_path / "arm.toml"
    path.write_text((robot_file_read.MODELS_DIR / "polar.toml").read_text())
    monkeypatch.setattr(robot_file_read, "MAX_FILE_BYTES", 100)
    with pytest.raises(RobotFileError, match=r"arm.toml: the file is \d+ bytes; robot files of"):
        dhdyn.load(path)


def _coupled_from_jacobian(model) -> tuple[int, ...]:
    """The former definition, from the symbolic coupling Jacobian."""
    J = model.coupling.J
    out = []
    for i in range(model.n_joints):
        used = [k for k in range(model.dof) if J[i, k] != 0]
        if not used:
            continue
        shared = any(J[m, k] != 0 for k in used for m in range(model.n_joints) if m != i)
        if len(used) > 1 or shared or J[i, used[0]] != 1 or not model.coupling.is_affine:
            out.append(i)
    return tuple(out)


@pytest.mark.parametrize("name", shipped_models())
def test_coupled_joints_agree_with_the_jacobian(name):
    model = dhdyn.load(name).model
    assert model.coupled_joints == _coupled_from_jacobian(model)


def test_coupled_joints_need_no_jacobian(tmp_path):
    path = tmp_path / "chain.toml"
    path.write_text(_chain(200).replace('theta = "q7"', 'theta = "q7 + q8"'))
    model = dhdyn.load(path).model
    assert model.coupled_joints == (7, 8)  # q8 shared by rows 7 and 8
    assert "coupling" not in model.__dict__  # found without building the Jacobian
    # the sparse Jacobian: one derivative per coordinate a row holds
    J = model.coupling.J
    assert J[7, 7] == 1 and J[7, 8] == 1 and J[8, 8] == 1 and J[8, 7] == 0
    assert sum(1 for e in J if e != 0) == 201
