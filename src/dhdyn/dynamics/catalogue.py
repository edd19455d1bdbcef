"""The catalogue of generated functions: one entry per function, read by every generator.

Each :class:`GeneratedEntry` says what a function of the generated code is called, what it
reads and returns and in what shape, how it is derived, and which paths offer it: the straight-
line programs (:mod:`dhdyn.dynamics.straightline`), the generators of C, Python and MATLAB
(:mod:`dhdyn.codegen.common` and its backends), the compiled path
(:mod:`dhdyn.codegen.compiled`, :class:`dhdyn.codegen.compiled_robot.CompiledRobot`), the
straight-line Python of single states (:mod:`dhdyn.codegen.scalar`), the backend chooser
(:mod:`dhdyn.codegen.choice`) and the FMU (:mod:`dhdyn.codegen.fmu`). Those modules take their
lists of names from here; none spells one of its own. Adding a generated function is one entry
here and its program (``src/dhdyn/codegen/README.md`` gives the steps).

:data:`CATALOGUE` is in the order files and method tables list the functions: the standard
ones, ``forward_dynamics`` (composed by each backend from tau and B, no program of its own),
then the optional ones; the last, ``forward_dynamics_derivatives``, is composed too (from the
forward dynamics and ``rnea_derivatives``), and generated wherever its parts are.
"""

from __future__ import annotations

from dataclasses import dataclass

PROGRAMS = ("straight-line", "regressor", "derivatives", "composed")
"""How an entry is derived: a program of :func:`dhdyn.dynamics.straightline.programs`, the
regressor of :mod:`dhdyn.dynamics.regressor`, a program of
:mod:`dhdyn.dynamics.rnea_derivatives_program`, or composed by each backend from other
functions, those of its :attr:`GeneratedEntry.composed_of` (forward dynamics: a Cholesky
solve of B against tau - phi - g; its derivatives: -B^-1 d tau / dq, -B^-1 d tau / dqd and
B^-1 from ``rnea_derivatives`` at qdd = forward_dynamics)."""

DIMENSIONS = ("dof", "3 dof", "p")
"""The symbolic sizes a shape may hold besides whole numbers: the coordinates, three blocks of
them (stacked derivatives) and the standard parameters (the regressor's columns)."""


@dataclass(frozen=True)
class GeneratedEntry:
    """One generated function.

    Attributes
    ----------
    name : str
        Its name everywhere: the generated ``PREFIX_name`` (C, MATLAB), ``name`` (Python), the
        method of the compiled and straight-line builds.
    inputs : tuple of str
        The state arrays it reads, in order, each (dof,) (``q``, ``qd``, ``qdd``, ``tau``).
    output : str
        The name of its output array (``tau``, ``B``, ...).
    shape : tuple of (int or str)
        The shape of one state's output; a str is one of :data:`DIMENSIONS`.
    summary : str
        One line on what it computes, for the generated comments; ``{where}`` is the frame the
        kinematics report (``tool in the world`` or ``last frame in frame 0``), ``{where_}``
        the same with a comma (``tool, in the world``).
    program : str
        How it is derived, one of :data:`PROGRAMS`.
    optional : bool
        Generated on request only (``functions=``, ``dhdyn codegen --extra``,
        ``dhdyn.compile(robot, functions=...)``).
    method : str
        The :class:`~dhdyn.Robot` method whose numbers it computes.
    returns : str
        What the compiled method returns, for its docstring (``{p}`` the number of
        parameters).
    single_state : bool
        A robot hands it to a build (the compiled path or the straight-line Python): its
        plain method calls the build's.
    fmu : bool
        The FMU's C needs it.
    numpy_keyword : str or None
        A keyword of the robot's method that only the NumPy path takes (the compiled method
        says so).
    batch_rows : bool
        A batch stacks each state's rows, (N * rows, cols), as ``robot.regressor`` does.
    parts : int
        The output is this many (dof, dof) blocks stacked, returned as a tuple of them.
    composed_of : tuple of str
        For a ``composed`` entry, the entries it is written from: a backend writes it where
        it generates them (:func:`with_parts` adds them to a request).
    """

    name: str
    inputs: tuple[str, ...]
    output: str
    shape: tuple[int | str, ...]
    summary: str
    program: str
    method: str
    returns: str
    optional: bool = False
    single_state: bool = False
    fmu: bool = False
    numpy_keyword: str | None = None
    batch_rows: bool = False
    parts: int = 1
    composed_of: tuple[str, ...] = ()

    def __post_init__(self):
        if self.program not in PROGRAMS:
            raise ValueError(
                f"{self.name}: program must be one of {PROGRAMS}, not {self.program!r}"
            )
        if bool(self.composed_of) != (self.program == "composed"):
            raise ValueError(f"{self.name}: composed_of is for (and needed by) composed entries")
        bad = [d for d in self.shape if not isinstance(d, int) and d not in DIMENSIONS]
        if bad:
            raise ValueError(f"{self.name}: shape dimensions {bad} are not in {DIMENSIONS}")

    @property
    def derivative(self) -> bool:
        """Derived by the analytical derivative recursion (d tau / dq, d tau / dqd)."""
        return self.program == "derivatives"

    @property
    def cholesky(self) -> bool:
        """Solves with the Cholesky factor of B (the composed ones: the forward dynamics and
        its derivatives): the C says where B is not positive definite."""
        return self.program == "composed"

    def sizes(self, dof: int, parameters: int = 0) -> tuple[int, ...]:
        """The shape for ``dof`` coordinates and ``parameters`` standard parameters."""
        values = {"dof": dof, "3 dof": 3 * dof, "p": parameters}
        return tuple(d if isinstance(d, int) else values[d] for d in self.shape)

    def summary_for(self, placed: bool) -> str:
        """:attr:`summary` for a model with (``placed``) or without ``[base]``/``[tool]``."""
        where = "tool in the world" if placed else "last frame in frame 0"
        return self.summary.format(where=where, where_=where.replace(" in ", ", in "))


_STATE = ("q", "qd", "qdd")

CATALOGUE = (
    GeneratedEntry(
        name="inverse_dynamics",
        inputs=_STATE,
        output="tau",
        shape=("dof",),
        summary="generalized forces tau = B(q) qdd + C(q, qd) qd + g(q)",
        program="straight-line",
        method="inverse_dynamics",
        returns="tau, shape (dof,) or (N, dof)",
        single_state=True,
        fmu=True,
        numpy_keyword="base",
    ),
    GeneratedEntry(
        name="mass_matrix",
        inputs=("q",),
        output="B",
        shape=("dof", "dof"),
        summary="mass matrix B(q), full and symmetric",
        program="straight-line",
        method="mass_matrix",
        returns="B, shape (dof, dof) or (N, dof, dof)",
        single_state=True,
        fmu=True,
    ),
    GeneratedEntry(
        name="coriolis_matrix",
        inputs=("q", "qd"),
        output="C",
        shape=("dof", "dof"),
        summary="Coriolis matrix C(q, qd) of the Christoffel symbols",
        program="straight-line",
        method="coriolis_matrix",
        returns="C, shape (dof, dof) or (N, dof, dof)",
        single_state=True,
    ),
    GeneratedEntry(
        name="velocity_torques",
        inputs=("q", "qd"),
        output="phi",
        shape=("dof",),
        summary="velocity torques phi(q, qd) = C(q, qd) qd",
        program="straight-line",
        method="velocity_torques",
        returns="phi = C qd, shape (dof,) or (N, dof)",
        single_state=True,
    ),
    GeneratedEntry(
        name="gravity_torques",
        inputs=("q",),
        output="g",
        shape=("dof",),
        summary="gravity torques g(q)",
        program="straight-line",
        method="gravity_torques",
        returns="g, shape (dof,) or (N, dof)",
        single_state=True,
    ),
    GeneratedEntry(
        name="forward_kinematics",
        inputs=("q",),
        output="T",
        shape=(4, 4),
        summary="pose T(q) of the {where}",
        program="straight-line",
        method="forward_kinematics",
        returns="T, shape (4, 4) or (N, 4, 4)",
        numpy_keyword="frame",
    ),
    GeneratedEntry(
        name="jacobian",
        inputs=("q",),
        output="J",
        shape=(6, "dof"),
        summary="geometric Jacobian [v; w] of the {where_}",
        program="straight-line",
        method="jacobian",
        returns="J = [v; w], shape (6, dof) or (N, 6, dof)",
        numpy_keyword="frame",
    ),
    GeneratedEntry(
        name="forward_dynamics",
        inputs=("q", "qd", "tau"),
        output="qdd",
        shape=("dof",),
        summary="qdd = B^-1 (tau - phi - g) by Cholesky",
        program="composed",
        method="forward_dynamics",
        returns="qdd, shape (dof,) or (N, dof)",
        single_state=True,
        composed_of=("inverse_dynamics", "mass_matrix"),
    ),
    GeneratedEntry(
        name="regressor",
        inputs=_STATE,
        output="Y",
        shape=("dof", "p"),
        summary="regressor Y(q, qd, qdd): tau = Y pi, pi the standard parameters",
        program="regressor",
        method="regressor",
        returns="Y, shape (dof, {p}) or (N * dof, {p})",
        optional=True,
        numpy_keyword="base",
        batch_rows=True,
    ),
    GeneratedEntry(
        name="dtau_dq",
        inputs=_STATE,
        output="D",
        shape=("dof", "dof"),
        summary="d tau / d q (q, qd, qdd), entry (i, j) = d tau_i / d q_j",
        program="derivatives",
        method="inverse_dynamics_derivatives",
        returns="d tau / dq, shape (dof, dof) or (N, dof, dof)",
        optional=True,
        fmu=True,
    ),
    GeneratedEntry(
        name="dtau_dqd",
        inputs=_STATE,
        output="D",
        shape=("dof", "dof"),
        summary="d tau / d qd (q, qd, qdd), entry (i, j) = d tau_i / d qd_j",
        program="derivatives",
        method="inverse_dynamics_derivatives",
        returns="d tau / dqd, shape (dof, dof) or (N, dof, dof)",
        optional=True,
        fmu=True,
    ),
    # the three of Pinocchio's computeRNEADerivatives (dtau_dq, dtau_dqd, B) from one pass
    GeneratedEntry(
        name="rnea_derivatives",
        inputs=_STATE,
        output="D",
        shape=("3 dof", "dof"),
        summary="[d tau / dq; d tau / dqd; B] (q, qd, qdd), stacked rows",
        program="derivatives",
        method="inverse_dynamics_derivatives",
        returns="(dtau_dq, dtau_dqd, B), each (dof, dof) or (N, dof, dof)",
        optional=True,
        parts=3,
    ),
    # Pinocchio's computeABADerivatives: one forward dynamics, one rnea_derivatives pass at its
    # qdd (B its third block) and solves with the Cholesky factor of B
    GeneratedEntry(
        name="forward_dynamics_derivatives",
        inputs=("q", "qd", "tau"),
        output="D",
        shape=("3 dof", "dof"),
        summary="[d qdd / dq; d qdd / dqd; B^-1] (q, qd, tau) at qdd = forward_dynamics, "
        "stacked rows",
        program="composed",
        method="forward_dynamics_derivatives",
        returns="(dqdd_dq, dqdd_dqd, dqdd_dtau), each (dof, dof) or (N, dof, dof)",
        optional=True,
        parts=3,
        composed_of=("inverse_dynamics", "mass_matrix", "rnea_derivatives"),
    ),
)
"""Every generated function, in the order files and method tables list them."""

ENTRIES = {entry.name: entry for entry in CATALOGUE}
"""Name -> its entry."""


def names(**where) -> tuple[str, ...]:
    """The names of the entries whose attributes equal ``where``, in catalogue order
    (``names(optional=True)``, ``names(program="straight-line")``).

    Raises
    ------
    ValueError
        For an attribute no entry has.
    """
    fields = GeneratedEntry.__dataclass_fields__.keys() | {"derivative", "cholesky"}
    unknown = sorted(set(where) - fields)
    if unknown:
        raise ValueError(f"catalogue entries have no attribute(s) {unknown}")
    return tuple(e.name for e in CATALOGUE if all(getattr(e, k) == v for k, v in where.items()))


STRAIGHT_LINE = names(program="straight-line")
"""The functions :func:`dhdyn.dynamics.straightline.programs` derives."""

EXPRESSIONS = names(optional=False, program="straight-line")
"""The functions every generated file holds, in order (derived from expressions)."""

OPTIONAL = names(optional=True)
"""The functions generated on request only."""

DERIVATIVES = names(derivative=True)
"""The optional functions of the derivative recursion."""

COMPOSED = names(program="composed")
"""The functions each backend writes from others (:attr:`GeneratedEntry.composed_of`)."""


def with_parts(functions) -> tuple[str, ...]:
    """``functions`` and, after them, the entries its composed ones are written from that it
    lacks (``forward_dynamics_derivatives`` brings ``rnea_derivatives``), each once."""
    out = dict.fromkeys(functions)
    for name in tuple(out):
        entry = ENTRIES.get(name)
        if entry is not None:
            out.update(dict.fromkeys(entry.composed_of))
    return tuple(out)


def composed_in(generated) -> tuple[str, ...]:
    """The optional composed entries whose parts are all among ``generated`` (names of the
    functions a backend prints): the ones it writes besides them."""
    have = set(generated)
    return tuple(
        e.name
        for e in CATALOGUE
        if e.program == "composed" and e.optional and have.issuperset(e.composed_of)
    )
