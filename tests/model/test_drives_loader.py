"""Robot-file keys of drives, transmission, springs and payload: what they read, and one clear
line naming the file and the field for every bad input."""

from __future__ import annotations

import pytest
import sympy as sp

import dhdyn
from dhdyn.cli.main import main
from dhdyn.errors import RobotFileError

BASE = """
name = "rr"
coordinates = ["q1", "q2"]

[constants]
Jm1 = 0.01
G1 = 50.0

[[joints]]
name = "joint1"
type = "revolute"
d = "0"
theta = "q1"
a = "0.3"
alpha = "0"
mass = "1.0"
com = ["-0.15", "0", "0"]
inertia = ["0", "0.01", "0.01", "0", "0", "0"]

[[joints]]
name = "joint2"
type = "revolute"
d = "0"
theta = "q2"
a = "0.2"
alpha = "0"
mass = "0.5"
"""

TRANSMISSION = """
[transmission]
actuators = ["m1", "m2"]
coordinates_from_actuators = [[1, 0], ["-0.5", 2]]
"""


def load_text(tmp_path, extra: str, name: str = "rr.toml") -> dhdyn.Robot:
    path = tmp_path / name
    path.write_text(BASE + extra)
    return dhdyn.load(path)


def test_keys_are_read_as_expressions_of_the_constants(tmp_path):
    robot = load_text(
        tmp_path,
        TRANSMISSION
        + """
[drives.m1]
rotor_inertia = "G1**2*Jm1"
viscous = 0.2
coulomb = "0.1"
offset = -0.05
coulomb_width = 0.02

[springs.q2]
stiffness = 3.0
rest = "pi/4"

[payload]
mass = 0.4
com = [0, 0, 0.05]
""",
    )
    spec = robot.model.drives
    assert spec.actuators == ("m1", "m2") and spec.has_transmission
    assert spec.coordinates_from_actuators == sp.Matrix([[1, 0], [sp.Rational(-1, 2), 2]])
    m1, m2 = spec.drives
    assert m1.rotor_inertia == sp.Symbol("G1", real=True) ** 2 * sp.Symbol("Jm1", real=True)
    assert float(m1.offset) == -0.05 and float(m1.coulomb_width) == 0.02
    assert m2.rotor_inertia == 0 and m2.viscous == 0  # an actuator without a table has none
    (spring,) = spec.springs
    assert spring.coordinate == 1 and spring.rest == sp.pi / 4
    payload = robot.model.joints[-1]
    assert payload.name == "payload" and payload.type == "fixed" and payload.parent == 1
    assert float(payload.mass) == 0.4


@pytest.mark.parametrize(
    ("extra", "field", "message"),
    [
        (
            '[transmission]\nactuators = ["m1"]\ncoordinates_from_actuators = [[1]]\n',
            "transmission.actuators",
            "1 actuators for 2 coordinates: the transmission must be square",
        ),
        (
            '[transmission]\nactuators = ["m1", "m2"]\n'
            "coordinates_from_actuators = [[1, 0, 0], [0, 1, 0]]\n",
            "transmission.coordinates_from_actuators",
            "must be a square 2x2",
        ),
        (
            '[transmission]\nactuators = ["m1", "m2"]\n'
            'coordinates_from_actuators = [[1, 2], ["0.5", 1]]\n',
            "transmission.coordinates_from_actuators",
            "the matrix is singular",
        ),
        ("[drives.q1]\nviscous = -0.1\n", "drives.q1.viscous", "must be non-negative, got -0.1"),
        ("[drives.q1]\ncoulomb = -1\n", "drives.q1.coulomb", "must be non-negative"),
        (
            '[drives.q2]\nrotor_inertia = "-Jm1"\n',
            "drives.q2.rotor_inertia",
            "must be non-negative, got -0.01",
        ),
        ("[drives.q1]\ncoulomb_width = 0\n", "drives.q1.coulomb_width", "must be positive"),
        ("[drives.q1]\ndamping = 1\n", "drives.q1.damping", "unknown key"),
        ("[drives.q3]\nviscous = 1\n", "drives.q3", "'q3' is not a coordinate"),
        (TRANSMISSION + "[drives.q1]\nviscous = 1\n", "drives.q1", "'q1' is not an actuator"),
        ("[springs.q3]\nstiffness = 1\n", "springs.q3", "'q3' is not a coordinate"),
        ("[springs.q1]\nstiffness = -2\n", "springs.q1.stiffness", "must be non-negative"),
        ('[springs.q1]\nstiffness = "q2"\n', "springs.q1.stiffness", "unknown name 'q2'"),
        ("[payload]\nmass = -1\n", "payload.mass", "non-negative"),
        ("[payload]\ncom = [0, 0]\n", "payload.com", "3 values"),
    ],
)
def test_bad_input_names_file_and_field(tmp_path, extra, field, message):
    with pytest.raises(
        RobotFileError, match="^rr.toml: field '" + field.replace(".", r"\.")
    ) as err:
        load_text(tmp_path, extra)
    text = str(err.value)
    assert message in text and "\n" not in text


def test_cli_prints_one_line(tmp_path, capsys):
    path = tmp_path / "rr.toml"
    path.write_text(BASE + "[springs.roll]\nstiffness = 1\n")
    code = main(["check", str(path)])
    lines = capsys.readouterr().err.strip().splitlines()
    assert code != 0
    assert len(lines) == 1 and "rr.toml: field 'springs.roll'" in lines[0], lines
