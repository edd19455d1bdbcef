"""The identification methods: one registry that the API, the Dask path and the CLI read.

A method is a row of :data:`METHODS`: how the base parameters are estimated from the sufficient
statistics (ordinary or weighted least squares, :func:`dhdyn.identification.estimation.
least_squares`) and whether the standard parameters are then found by the physically
consistent semidefinite program (:func:`dhdyn.identification.estimation.
consistent_parameters`, with the plausibility bounds) or as the least change of the reference
values. ``dhdyn identify --method`` offers exactly these names, with these summaries.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Method:
    """One identification method.

    Attributes
    ----------
    name : str
        What ``method=`` and ``--method`` take.
    weighting : {"ols", "wls"}
        The least squares of the base parameters (and of their covariance): ordinary, or
        weighted by each coordinate's noise, re-estimated from its residual.
    consistent : bool
        Standard parameters from the physically consistent fit (positive semidefinite
        pseudo-inertias, non-negative drive terms, the plausibility bounds), else the
        smallest change of the reference parameters that gives the base estimate.
    summary : str
        One line for ``--help`` and the docs.
    """

    name: str
    weighting: str
    consistent: bool
    summary: str


METHODS: dict[str, Method] = {
    m.name: m
    for m in (
        Method("ols", "ols", False, "ordinary least squares of the base parameters"),
        Method(
            "wls",
            "wls",
            False,
            "least squares weighted by each coordinate's noise (re-estimated from its residual)",
        ),
        Method(
            "consistent",
            "wls",
            True,
            "weighted least squares, then a physically consistent and plausible arm "
            "(semidefinite program with the plausibility bounds)",
        ),
    )
}
"""Every method, by name."""

DEFAULT_METHOD = "wls"
"""The default of ``dhdyn.identify``, ``dhdyn.identification.identify``, the Dask path and
``dhdyn identify``."""


def method_named(name) -> Method:
    """The :class:`Method` called ``name``; a ``ValueError`` naming the choices otherwise."""
    method = METHODS.get(name) if isinstance(name, str) else None
    if method is None:
        raise ValueError(f"method must be one of {', '.join(METHODS)}; got {name!r}")
    return method
