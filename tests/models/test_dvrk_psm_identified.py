"""The shipped dvrk-psm-identified: the parameters identified from WPI's public runs
(benchmarks/wpi_psm.py --write: the default fit, with dvrk-psm's [identification.bounds]), on
dvrk-psm's kinematics and structure. Checked: the same kinematics and transmission as dvrk-psm,
every body physically consistent (pseudo-inertia positive semidefinite) and plausible (the
issue's targets: no body over 10 kg, under 20 kg in all, principal inertias under 1 kg m^2),
friction non-negative, the same plausibility bounds as dvrk-psm with its own values inside
them, and the provenance stated."""

from __future__ import annotations

import numpy as np

import dhdyn
from dhdyn.identification.bounds import Bounds
from dhdyn.identification.fit import parameter_structure
from dhdyn.model.inertial import inertial_from_parameters, pseudo_inertia


def test_same_arm_as_dvrk_psm(rng):
    ident, psm = dhdyn.load("dvrk-psm-identified"), dhdyn.load("dvrk-psm")
    assert ident.coordinates == psm.coordinates and ident.parameters == psm.parameters
    np.testing.assert_array_equal(ident.coordinates_from_actuators, psm.coordinates_from_actuators)
    lo, hi = np.array(
        [[-1.5, -0.9, 0.0, -4.5, -1.3, -1.3, -0.6], [1.5, 0.9, 0.24, 4.5, 1.3, 1.3, 1.3]]
    )
    q = rng.uniform(lo, hi, (5, 7))
    np.testing.assert_allclose(ident.forward_kinematics(q), psm.forward_kinematics(q), atol=1e-12)


def test_physical_and_plausible():
    robot = dhdyn.load("dvrk-psm-identified")
    pi = robot.parameter_vector()
    structure = parameter_structure(robot)
    total = 0.0
    for name, k in structure.bodies:
        body = pi[k : k + 10]
        assert np.linalg.eigvalsh(pseudo_inertia(body)).min() >= -1e-9, name
        m, _, inertia = inertial_from_parameters(body)
        xx, yy, zz, xy, xz, yz = inertia
        moments = np.linalg.eigvalsh(np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]]))
        assert 0 <= m <= 10.0 and moments.max() < 1.0, name
        total += m
    assert total < 20.0
    assert np.all(pi[list(structure.nonnegative)] >= 0)


def test_carries_dvrk_psms_bounds_and_lies_inside_them():
    ident, psm = dhdyn.load("dvrk-psm-identified"), dhdyn.load("dvrk-psm")
    # the table as read, drive and friction ranges included, is dvrk-psm's
    assert ident.model.identification_bounds == psm.model.identification_bounds
    assert ident.model.identification_bounds["drives"]
    # its values inside them, checked here from the masses and the bounds' own numbers too
    bounds = Bounds.of_robot(ident)
    pi = ident.parameter_vector()
    assert bounds.check(pi, parameter_structure(ident)) == []
    names = list(ident.parameters)
    for owner, ranges in bounds.drives.items():
        for key, (lo, hi) in ranges.items():
            assert lo <= pi[names.index(f"{owner}.{key}")] <= hi, (owner, key)
    masses = [
        inertial_from_parameters(pi[k : k + 10])[0] for _, k in parameter_structure(ident).bodies
    ]
    assert sum(masses) <= bounds.total_mass


def test_provenance():
    source = dhdyn.load("dvrk-psm-identified").model.reference
    for what in ("one_results.csv", "WPI-AIM/dvrk_dynamics_identification", "not included"):
        assert what in source
