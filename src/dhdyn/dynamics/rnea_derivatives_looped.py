"""d tau / dq, d tau / dqd and B of a long serial chain as the recording of one generic row.

The straight-line program (:mod:`dhdyn.dynamics.rnea_derivatives_program`) records the
recursion row by row with each row's numbers: for a chain whose DH entries and inertias are
general numbers nothing folds, and its C grows by some 700 operations per row and 36 per pair
of joints (126 kB of machine code for 12 joints, more than a core's instruction cache: the
call is then bound by fetching its instructions, not by its arithmetic). Here the same steps
(:mod:`dhdyn.dynamics.rnea_derivatives_steps`) are recorded once each with symbols for their
inputs: a row of the forward pass (its constants, the parent's state and the joint's value
and rates), a row's vectors u and w, a column's vectors c, 2 dV, phi and psi, and the entries
of one pair. The C calls the row's function once per row with that row's constants from a
table, sums the subtrees in a loop and runs the pairs in loops: the same operations, a few
kilobytes of code.

It takes a serial chain of revolute and prismatic rows (each row's parent the row before it),
every coordinate a joint (the identity coupling), no drive terms, with the constants
substituted; anything else keeps the straight-line program alone.
"""

from __future__ import annotations

from dataclasses import dataclass

import sympy as sp

from dhdyn.dynamics.drives import symbolic_drive_terms
from dhdyn.dynamics.newton_euler import BodyParameters
from dhdyn.dynamics.program import Program
from dhdyn.dynamics.program_setup import (
    Setup,
    body_parameters,
    is_identity,
    joint_coupling,
    setup_for,
)
from dhdyn.dynamics.recording import Mat, RecordingOps, Vec, inertia_matrix
from dhdyn.dynamics.rnea_derivatives_steps import (
    Spatial,
    accelerated,
    column_forces,
    column_motions,
    entries_below,
    fold,
    forward_row,
    joint_vectors,
)
from dhdyn.kinematics.dh import transform_from_dh
from dhdyn.model.robot_model import Convention

__all__ = ["STATE", "LoopedDerivatives", "Step", "looped_program", "steps_for"]

# A row's state, as the C keeps it (one array of 64 per row): the entries from "m" on are
# the ones summed over a subtree (the body's inertia, wrench, momentum and A become the
# composite's)
STATE = {"R": 0, "o": 9, "S": 12, "dV": 18, "v": 24, "a": 30, "m": 36, "h": 37, "I": 40}
STATE.update({"F": 46, "P": 52, "A": 55})
STATE_SIZE = 64
SUMMED = STATE["m"]
"""Entries SUMMED .. STATE_SIZE - 1 of a row's state are summed tip to base."""

# the row's constants in its table: the twist's cosine and sine, a, d, the cosine and sine of
# theta (those of a revolute row's d, a prismatic row's theta unused), then the body about Q:
# m, h (3), the inertia (xx, yy, zz, xy, xz, yz)
CONSTANTS = 16
_INERTIA_ORDER = ((0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2))
_STORED = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))  # I's entries in the state


@dataclass(frozen=True)
class Step:
    """One recorded step: ``program``'s temporaries, then ``outputs[k]`` written to entry k of
    its output array (entry ``slots[k]`` where given); ``inputs`` maps each input symbol to
    (array, index). Temporaries no output reads are not written."""

    program: Program
    inputs: dict
    outputs: tuple
    slots: tuple | None = None


@dataclass(frozen=True)
class LoopedDerivatives:
    """The steps of a chain's ``rnea_derivatives`` (module text).

    Attributes
    ----------
    rows : tuple of (int, tuple of float)
        Per row: which of ``row_steps`` it runs, and its CONSTANTS numbers.
    row_steps : tuple of Step
        Inputs ``k`` (the row's constants), ``parent`` (the parent's state, the base's for
        the first row) and ``x`` (0: the joint value, 1: qd, 2: qdd); output: the row's state.
    values : tuple of sympy.Expr
        Per row, its joint value, qd and qdd (in the function's inputs), after ``setup``'s
        temporaries.
    setup : Program
        What the joint values read (offsets).
    joint : Step
        Input ``state`` (the row's, summed): output (u, w, tau) of the row (10).
    columns : tuple of Step
        Inputs ``parent`` (the parent's state or the base's) and ``state``: the column's
        vectors (c, 2 dV, phi, psi, S, dV; 36), those that qdd does not enter (2 dV, psi, S,
        dV) by the first, the others (c, phi) by the second.
    accelerate : Step
        Inputs ``state`` (the row's at qdd = 0, summed), ``abar`` (the parent's part of the
        acceleration that qdd makes) and ``x[2]`` (qdd): output (abar, a, Yc abar_p + F0)
        of the row (18; :func:`dhdyn.dynamics.rnea_derivatives_steps.accelerated`), for the
        forward dynamics' derivatives, which find qdd between the two halves.
    below, above : tuple of sympy.Expr
        The entries of one pair of row i and column j, of the symbols of ``pair_inputs``:
        (d tau_i / d q_j, d tau_i / d qd_j, B_ij) for row i in the subtree of column j, and
        (d tau_i / d q_j, d tau_i / d qd_j, B_ij) for row i above it.
    pair_inputs : dict
        Symbol -> (array, entry, side): entry of the joint output (array ``U``) or of the
        column output (``C``) of row i or column j (side ``"i"`` or ``"j"``).
    gravity : tuple of sympy.Expr
        The base's linear acceleration is -gravity.
    """

    rows: tuple
    row_steps: tuple
    values: tuple
    setup: Program
    joint: Step
    columns: tuple
    accelerate: Step
    below: tuple
    above: tuple
    pair_inputs: dict
    gravity: tuple


def _symbols(name: str, count: int, inputs: dict, array: str, start: int = 0) -> list:
    out = [sp.Symbol(f"_{name}{k}") for k in range(count)]
    inputs.update((s, (array, start + k)) for k, s in enumerate(out))
    return out


class _TableOps(RecordingOps):
    """RecordingOps whose sin and cos of the row's constant angles are table entries."""

    def __init__(self, program: Program, trig: dict):
        super().__init__(program)
        self._table = trig

    def _trig(self, f, x):
        found = self._table.get((f, x))
        return found if found is not None else super()._trig(f, x)


def _state_inputs(inputs: dict, array: str, tag: str) -> dict:
    """The symbols of one state array's entries, by part (R a Mat, motions pairs of Vec)."""
    s = _symbols(tag, STATE_SIZE, inputs, array)

    def vec(key, offset=0):
        start = STATE[key] + offset
        return Vec(s[start : start + 3])

    def motion(key):
        return (vec(key), vec(key, 3))

    inertia = [[None] * 3 for _ in range(3)]
    for k, (r, c) in enumerate(_STORED):
        inertia[r][c] = inertia[c][r] = s[STATE["I"] + k]
    return {
        "R": Mat(s[0:9]),
        "o": vec("o"),
        "S": motion("S"),
        "dV": motion("dV"),
        "v": motion("v"),
        "a": motion("a"),
        "Y": (s[STATE["m"]], vec("h"), Mat(e for row in inertia for e in row)),
        "F": motion("F"),
        "P": vec("P"),
        "A": Mat(s[STATE["A"] : STATE["A"] + 9]),
    }


def _row_step(standard: bool, rotates: bool, at_parent: bool) -> Step:
    program, inputs = Program(), {}
    k = _symbols("k", CONSTANTS, inputs, "k")
    parent = _state_inputs(inputs, "parent", "p")
    x, qd, qdd = _symbols("x", 3, inputs, "x")
    alpha, theta = sp.Symbol("_alpha"), sp.Symbol("_theta")
    trig = {(sp.cos, alpha): k[0], (sp.sin, alpha): k[1], (sp.cos, theta): k[4]}
    trig[sp.sin, theta] = k[5]
    ops = _TableOps(program, trig)
    d, th = (k[3], x) if rotates else (x, theta)
    R, p = transform_from_dh(
        d, th, k[2], alpha, Convention.STANDARD if standard else Convention.MODIFIED, ops
    )
    body = BodyParameters(k[6], Vec(k[7:10]), inertia_matrix(k[10:16]), at_parent)
    above = (parent["R"], parent["o"], parent["v"], parent["a"])
    R0, o0, S, dV, v, a, Y, f, P, A = forward_row(
        ops, program, (True, rotates, standard), R, p, body, above, (qd, qdd)
    )
    m, h, inertia = Y
    outputs = [
        *R0.entries,
        *o0,
        *S[0],
        *S[1],
        *dV[0],
        *dV[1],
        *v[0],
        *v[1],
        *a[0],
        *a[1],
        m,
        *h,
        *(inertia[r, c] for r, c in _STORED),
        *f[0],
        *f[1],
        *P,
        *A.entries,
    ]
    return Step(program, inputs, tuple(outputs))


def _joint_step() -> Step:
    program, inputs = Program(), {}
    state = _state_inputs(inputs, "state", "s")
    ops = RecordingOps(program)
    Pc2 = ops._vec(2 * e for e in state["P"])
    u, w, tau = joint_vectors(ops, program, state["Y"], state["A"], Pc2, state["S"], state["F"])
    return Step(program, inputs, (*u[0], *u[1], *w, tau))


def _accelerate_step() -> Step:
    program, inputs = Program(), {}
    state = _state_inputs(inputs, "state", "s")
    abar_p = _symbols("b", 6, inputs, "abar")
    (qdd,) = _symbols("x", 1, inputs, "x", 2)
    motion = (Vec(abar_p[:3]), Vec(abar_p[3:]))
    out = accelerated(program, state["S"], state["a"], state["F"], state["Y"], motion, qdd)
    return Step(program, inputs, tuple(e for m in out for part in m for e in part))


def _column_steps() -> tuple[Step, Step]:
    """A column's vectors that qdd does not enter (2 dV, psi, S, dV: entries 6..11 and 18..35
    of its output) and those it does (c, phi: 0..5 and 12..17)."""
    steps = []
    for accelerations in (False, True):
        program, inputs = Program(), {}
        parent = _state_inputs(inputs, "parent", "p")
        state = _state_inputs(inputs, "state", "s")
        ops = RecordingOps(program)
        S, dV = state["S"], state["dV"]
        a_p, F = (parent["a"], state["F"]) if accelerations else (None, None)
        dV2, c = column_motions(program, parent["v"], a_p, S, dV)
        composite = (state["Y"], state["A"], ops._vec(2 * e for e in state["P"]))
        phi, psi = column_forces(program, composite, S, F, dV, dV2, c)
        vectors = (c, phi) if accelerations else (dV2, psi, S, dV)
        slots = (*range(6), *range(12, 18)) if accelerations else (*range(6, 12), *range(18, 36))
        outputs = tuple(e for m in vectors for part in m for e in part)
        steps.append(Step(program, inputs, outputs, slots))
    return tuple(steps)


def _pairs():
    """The entries of one pair (row i, column j) of the symbols of the columns' vectors."""
    inputs = {}

    def vector(name, array, start, side, count=6):
        out = [sp.Symbol(f"_{name}{k}") for k in range(count)]
        inputs.update((s, (array, start + k, side)) for k, s in enumerate(out))
        return (tuple(out[:3]), tuple(out[3:])) if count == 6 else tuple(out)

    u, w, uj = vector("u", "U", 0, "i"), vector("w", "U", 6, "i", 3), vector("uj", "U", 0, "j")
    c, dV2 = vector("c", "C", 0, "j"), vector("dV2", "C", 6, "j")
    phi, psi = vector("phi", "C", 12, "j"), vector("psi", "C", 18, "j")
    S, dV, Si = vector("S", "C", 24, "j"), vector("dV", "C", 30, "j"), vector("Si", "C", 24, "i")
    below = entries_below(u, w, S, dV, dV2, c)
    above = (Spatial.power(Si, phi), Spatial.power(Si, psi), Spatial.power(Si, uj))
    return below, above, inputs


def eligible(setup: Setup, J) -> bool:
    """Whether ``looped_program`` takes the model of ``setup`` (module text), its coupling's
    J given."""
    model = setup.model
    serial = all(j.parent == i - 1 for i, j in enumerate(model.joints))
    moving = all(j.type.kind.moves for j in model.joints)
    drives = symbolic_drive_terms(model, model.q, setup.qd, setup.qdd, True)
    return setup.substitute and serial and moving and is_identity(J) and drives is None


def looped_program(setup: Setup) -> LoopedDerivatives | None:
    """The steps of ``rnea_derivatives`` for the chain of ``setup`` (module text), or None
    where the model is not one they take (:func:`eligible`).

    Parameters
    ----------
    setup : Setup
        The model, numeric constants, gravity and rate symbols
        (:func:`dhdyn.dynamics.straightline.setup_for`).

    Returns
    -------
    LoopedDerivatives or None
    """
    model = setup.model
    program = Program()
    values, J, _ = joint_coupling(setup, program)
    if not eligible(setup, J):
        return None
    standard = model.convention is Convention.STANDARD
    # the numbers of the rows and bodies (substituted and folded: nothing is named)
    bodies = body_parameters(model, Program(), True, fold)
    if any(row.origin is not None for row, _ in bodies):
        return None
    kinds, steps, rows = {}, [], []
    for joint, (row, body) in zip(model.joints, bodies, strict=True):
        kind = (joint.type.kind.rotates, bool(body.at_parent_origin))
        if kind not in kinds:
            kinds[kind] = len(steps)
            steps.append(_row_step(standard, *kind))
        d, theta, a, alpha = row.entries(0)
        numbers = [sp.cos(alpha), sp.sin(alpha), a, d, sp.cos(theta), sp.sin(theta)]
        numbers += [body.mass, *body.first_moment]
        numbers += [body.inertia[r, c] for r, c in _INERTIA_ORDER]
        rows.append((kinds[kind], tuple(float(sp.sympify(v).evalf(20)) for v in numbers)))
    rates = list(zip(values, setup.qd, setup.qdd, strict=True))
    below, above, pair_inputs = _pairs()
    return LoopedDerivatives(
        rows=tuple(rows),
        row_steps=tuple(steps),
        values=tuple(rates),
        setup=program,
        joint=_joint_step(),
        columns=_column_steps(),
        accelerate=_accelerate_step(),
        below=below,
        above=above,
        pair_inputs=pair_inputs,
        gravity=tuple(setup.gravity),
    )


def steps_for(model) -> LoopedDerivatives | None:
    """:func:`looped_program` of ``model`` with numeric constants and gravity as the generated
    code's parameters (what the C backend prints), or None."""
    return looped_program(setup_for(model, "numeric", "symbolic"))
