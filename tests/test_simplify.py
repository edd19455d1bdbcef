"""Display forms of the symbolic model: equal to the derivation, and the textbook form."""

import pytest
import sympy as sp

import dhdyn
from dhdyn.simplify import tree_size


def test_planar_2r_mass_matrix_display_form_is_the_textbook_one():
    """Siciliano eq. 7.83 with centres of mass at mid-link, I = m l^2 / 12 about z."""
    robot = dhdyn.load("planar-2r")
    sym = robot.symbolic()
    c = robot.model.constant_symbols
    l1, l2, m1, m2, I1, I2 = (c[k] for k in ("l1", "l2", "m1", "m2", "I1zz", "I2zz"))
    q2 = robot.model.q[1]
    expected = sp.Matrix(
        [
            [
                I1 + m1 * l1**2 / 4 + I2 + m2 * (l1**2 + l2**2 / 4 + l1 * l2 * sp.cos(q2)),
                I2 + m2 * (l2**2 / 4 + l1 * l2 * sp.cos(q2) / 2),
            ],
            [I2 + m2 * (l2**2 / 4 + l1 * l2 * sp.cos(q2) / 2), I2 + m2 * l2**2 / 4],
        ]
    )
    shown = sym.simplified("B")
    assert sp.expand(shown - expected) == sp.zeros(2, 2)
    assert sum(tree_size(e) for e in shown) < sum(tree_size(e) for e in sym.B)


def test_unknown_quantity():
    with pytest.raises(ValueError, match="no symbolic quantity 'M'"):
        dhdyn.load("polar").symbolic().simplified("M")


def test_forward_kinematics_display_form():
    from dhdyn.kinematics.symbolic import symbolic_forward_kinematics

    model = dhdyn.load("polar").model
    T = symbolic_forward_kinematics(model)
    theta1, d2 = model.q
    # RP arm: the prismatic joint slides along z1 = (sin theta1, -cos theta1, 0)
    assert sp.expand(
        T[:3, 3] - sp.Matrix([d2 * sp.sin(theta1), -d2 * sp.cos(theta1), 0])
    ) == sp.zeros(3, 1)


def test_expanded_terms_bounds_the_terms_of_the_expansion():
    """expanded_terms is an upper bound on the terms sympy's expand produces (checked on
    products of sums, powers and trig functions), exact when nothing cancels."""
    import random

    from dhdyn.simplify import expanded_terms

    x, y, z = sp.symbols("x y z")
    atoms = [x, y, z, sp.cos(x), sp.sin(y), sp.Integer(2)]
    rng = random.Random(3)
    for _ in range(200):
        expr = rng.choice(atoms)
        for _ in range(rng.randint(1, 5)):
            other = rng.choice(atoms) + rng.choice(atoms) * rng.choice(atoms)
            expr = rng.choice([expr + other, expr * other, expr**2 * other])
        assert len(sp.Add.make_args(sp.expand(expr))) <= expanded_terms(expr)
    assert expanded_terms((x + y) * (x + z + 1)) == 6
    assert expanded_terms((x + y + z) ** 3) == 27  # a bound: expand gives 10 terms
