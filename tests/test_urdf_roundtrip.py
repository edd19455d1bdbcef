"""Every public URDF in reach, in and out: each URDF of example-robot-data 6.0.0 that Pinocchio
reads (vendored without meshes under ``tests/data/urdf``, see its README) is imported, its robot
file loaded, exported again, and Pinocchio on the export gives Pinocchio-on-the-original's link
frames, ``rnea``, ``crba`` and gravity torques to 1e-9 (every mimic joint projected through its
URDF relation ``multiplier * driver + offset``). The peer is Pinocchio's own URDF parser
(urdfdom), which shares no code with dhdyn's import.

The files dhdyn refuses are listed in ``REFUSED`` with the reason ``docs/any-arm.md`` gives, and
the test checks that each is refused for that reason.
"""

from __future__ import annotations

import math
import warnings
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import dhdyn
from dhdyn.errors import RobotFileWarning
from dhdyn.io.urdf_import import UrdfError, _identifier, import_urdf
from dhdyn.io.urdf_write import urdf_from_robot

pin = pytest.importorskip("pinocchio")

DATA = Path(__file__).parent / "data" / "urdf"
TOL = 1e-9

REFUSED = {
    # the mimic joints follow joints that do not exist ('index_q1'; the hands' are
    # 'Left_index_q1'): Pinocchio with mimic=True refuses it too
    "alex_description/urdf/alex_psyonic_hands.urdf": "which is no independent moving joint",
    # no moving joint (a bare quadrotor body): a robot with no coordinate has nothing to compute
    "hector_description/robots/quadrotor_base.urdf": "no revolute, continuous or prismatic",
    "iris_description/robots/iris_simple.urdf": "no revolute, continuous or prismatic",
    # the waist link's inertia is not positive semi-definite by 0.0213 kg m^2: no rigid body
    "romeo_description/urdf/romeo_laas_small.urdf": "not positive semi-definite",
}
ALL = sorted(str(p.relative_to(DATA)) for p in DATA.rglob("*.urdf"))
ACCEPTED = [name for name in ALL if name not in REFUSED]


def test_the_vendored_set_is_example_robot_data():
    """The 68 non-empty URDFs of example-robot-data 6.0.0 (ur3.urdf there is an empty file)."""
    assert len(ALL) == 68
    assert set(REFUSED) <= set(ALL)
    assert not any(p.suffix.lower() in {".stl", ".dae", ".obj"} for p in DATA.rglob("*"))


def _configuration(model, u):
    """Pinocchio's q for joint angles u (nv,): continuous joints as (cos, sin)."""
    q = pin.neutral(model)
    for j in range(1, model.njoints):
        joint = model.joints[j]
        if joint.nq == 2:
            q[joint.idx_q : joint.idx_q + 2] = [math.cos(u[joint.idx_v]), math.sin(u[joint.idx_v])]
        elif joint.nq == 1:
            q[joint.idx_q] = u[joint.idx_v]
    return q


def _projection(model, dof, value_of):
    """(U (nv, dof), offsets (nv,)) with the Pinocchio joint values u = U q + offsets;
    ``value_of(name)`` is (coordinate index, multiplier, offset) of a URDF joint."""
    U = np.zeros((model.nv, dof))
    offsets = np.zeros(model.nv)
    for jid in range(1, model.njoints):
        if model.joints[jid].nv == 0:
            continue
        k, m, c = value_of(model.names[jid])
        v = model.joints[jid].idx_v
        U[v, k], offsets[v] = m, c
    return U, offsets


def _original_values(path, robot):
    """Each URDF joint of the original as (coordinate, multiplier, offset) of dhdyn's q."""
    index = {c: k for k, c in enumerate(robot.coordinates)}
    mimic = {}
    for j in ET.parse(path).getroot().findall("joint"):
        m = j.find("mimic")
        if m is not None:
            mimic[j.get("name")] = (
                m.get("joint"),
                float(m.get("multiplier", 1.0)),
                float(m.get("offset", 0.0)),
            )

    def value_of(name):
        if name in mimic:
            driver, m, c = mimic[name]
            return index[_identifier(driver)], m, c
        return index[_identifier(name)], 1.0, 0.0

    return value_of


def _export_values(doc, robot):
    index = {name: k for k, name in enumerate(doc.coordinate_joints)}

    def value_of(name):
        if name in doc.mimics:
            m = doc.mimics[name]
            return index[m.joint], m.multiplier, m.offset
        return index[name], 1.0, 0.0

    return value_of


def _frame(model, data, name):
    return data.oMf[model.getFrameId(name, pin.FrameType.BODY)].homogeneous


@pytest.mark.parametrize("name", ACCEPTED)
def test_round_trip_matches_pinocchio_on_the_original(name, tmp_path):
    path = DATA / name
    original = pin.buildModelFromUrdf(str(path))  # every joint its own, mimic tags unused
    imported = import_urdf(path)
    toml = tmp_path / "robot.toml"
    toml.write_text(imported.text, encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RobotFileWarning)  # triangle, negligible projections
        robot = dhdyn.load(toml)
    doc = urdf_from_robot(robot)
    out = tmp_path / "export.urdf"
    doc.write(out)
    exported = pin.buildModelFromUrdf(str(out))
    U0, c0 = _projection(original, robot.dof, _original_values(path, robot))
    U1, c1 = _projection(exported, robot.dof, _export_values(doc, robot))
    d0, d1 = original.createData(), exported.createData()
    rng = np.random.default_rng(sum(name.encode()))
    for q, qd, qdd in rng.uniform(-1, 1, (2, 3, robot.dof)):
        p0, p1 = _configuration(original, U0 @ q + c0), _configuration(exported, U1 @ q + c1)
        pin.forwardKinematics(original, d0, p0)
        pin.updateFramePlacements(original, d0)
        pin.forwardKinematics(exported, d1, p1)
        pin.updateFramePlacements(exported, d1)
        for link, (row, T) in imported.link_frames.items():
            ours = _frame(exported, d1, doc.frame_links[row]) @ T
            assert np.abs(ours - _frame(original, d0, link)).max() < TOL, link
        tau0 = U0.T @ pin.rnea(original, d0, p0, U0 @ qd, U0 @ qdd)
        tau1 = U1.T @ pin.rnea(exported, d1, p1, U1 @ qd, U1 @ qdd)
        scale = max(1.0, np.abs(tau0).max())
        assert np.abs(tau1 - tau0).max() < TOL * scale
        M0 = pin.crba(original, d0, p0)
        M1 = pin.crba(exported, d1, p1)
        M0, M1 = (np.triu(M) + np.triu(M, 1).T for M in (M0, M1))
        B0, B1 = U0.T @ M0 @ U0, U1.T @ M1 @ U1
        assert np.abs(B1 - B0).max() < TOL * max(1.0, np.abs(B0).max())
        g0 = U0.T @ pin.computeGeneralizedGravity(original, d0, p0)
        g1 = U1.T @ pin.computeGeneralizedGravity(exported, d1, p1)
        assert np.abs(g1 - g0).max() < TOL * max(1.0, np.abs(g0).max())


@pytest.mark.parametrize("name", sorted(REFUSED))
def test_refused_files_are_refused_for_the_documented_reason(name):
    pin.buildModelFromUrdf(str(DATA / name))  # Pinocchio (without mimic) reads each
    with pytest.raises(UrdfError, match=REFUSED[name]):
        dhdyn.load(DATA / name)


def test_refused_files_are_listed_in_the_docs():
    text = (Path(__file__).parents[1] / "docs" / "any-arm.md").read_text(encoding="utf-8")
    for name in REFUSED:
        assert Path(name).name in text, name
