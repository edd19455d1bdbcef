"""Plausibility bounds of the consistent fit: every bound holds on the result (checked from the
parameters, not the solver's word), bounds that contain the truth leave it recovered within its
uncertainty, and bad bounds files get one clear message."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from identification_support import simulated_run, trajectory
from scipy.stats import chi2

import dhdyn
from dhdyn.cli.main import main
from dhdyn.errors import RobotFileError
from dhdyn.identification import identify
from dhdyn.identification.fit import Bounds, base_of, parameter_structure
from dhdyn.model.inertial import inertial_from_parameters
from dhdyn.text import markdown_text

CHI2_LEVEL = 0.999


@pytest.fixture(scope="module")
def puma_run():
    robot = dhdyn.load("puma560").with_constants(I1xx=0.35, I1zz=0.35, I3zz=0.025)
    run, _ = simulated_run(robot, trajectory(robot, seed=3), 500, seed=4)
    return robot, run


def test_bounds_that_hold_the_truth_keep_it(puma_run):
    robot, run = puma_run
    structure = parameter_structure(robot)
    pi = robot.parameter_vector()
    bodies = {}
    for name, k in structure.bodies:
        m = pi[k]
        if m <= 0:
            continue
        c = pi[k + 1 : k + 4] / m
        bodies[name] = {
            "mass": [0.5 * m, 2.0 * m],
            "com_min": list(c - 0.2),
            "com_max": list(c + 0.2),
            "ellipsoid_center": list(c),
            "ellipsoid_semi_axes": [0.6, 0.6, 0.6],
        }
    bounds = Bounds.from_data(
        {"total_mass": 2.0 * pi[[k for _, k in structure.bodies]].sum(), "bodies": bodies}, robot
    )
    assert bounds.check(pi, structure) == []  # the truth is inside
    fit = identify(robot, [run], method="consistent", prior="file", bounds=bounds)
    assert fit.info["bounds_broken"] == []
    truth = base_of(robot).values()
    d = fit.values - truth
    assert float(d @ np.linalg.solve(fit.covariance, d)) < chi2.ppf(CHI2_LEVEL, len(truth))


def test_every_bound_holds_on_the_result(puma_run):
    """Tight bounds that the unbounded fit breaks: the bounded one keeps them, checked from
    its parameters (mass, centre of mass, and the second moments inside the ellipsoid by the
    body's own inertia: sum over the axes of (second moment / r^2) <= m for a centred ball)."""
    robot, run = puma_run
    structure = parameter_structure(robot)
    name, k = structure.bodies[2]
    free = identify(robot, [run], method="consistent")
    m_free = free.parameters[k]
    hi = 0.5 * m_free
    data = {
        "bodies": {
            name: {
                "mass": [0.0, hi],
                "ellipsoid_center": [0.0, 0.0, 0.0],
                "ellipsoid_semi_axes": [0.5, 0.5, 0.5],
            }
        },
        "total_mass": 30.0,
    }
    fit = identify(robot, [run], method="consistent", bounds=data)
    m, c, inertia = inertial_from_parameters(fit.parameters[k : k + 10])
    assert m <= hi * (1 + 1e-6)
    # the second moments about the frame origin, sum_i integral x_i^2 dm, from the inertia
    Io = fit.parameters[k + 4 : k + 7]
    second = (Io.sum() / 2 - Io).sum()
    assert second / 0.5**2 <= m * (1 + 1e-5) + 1e-9
    masses = [fit.parameters[j] for _, j in structure.bodies]
    assert sum(masses) <= 30.0 * (1 + 1e-6)


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"bodies": {"nosuch": {"mass": [0, 1]}}}, r"bodies.nosuch: no body of that name"),
        ({"bodies": {"joint2": {"mass": [2, 1]}}}, r"bodies.joint2.mass: need 0 <= lo <= hi"),
        ({"bodies": {"joint2": {"density": 1}}}, r"bodies.joint2.density: unknown key"),
        ({"bodies": {"joint2": {"com_min": [0, 0, 0]}}}, r"com_min and com_max go together"),
        ({"total_mass": -1}, r"total_mass must be a positive number"),
        ({"mass": 1}, r"unknown key 'mass'"),
    ],
)
def test_bad_bounds(puma_run, data, match):
    robot, _ = puma_run
    with pytest.raises(ValueError, match=match):
        Bounds.from_data(data, robot)


def test_bounds_file_and_method(puma_run, tmp_path):
    robot, run = puma_run
    with pytest.raises(ValueError, match="no such bounds file"):
        identify(robot, [run], method="consistent", bounds=tmp_path / "missing.toml")
    (tmp_path / "b.toml").write_text("total_mass = [")
    with pytest.raises(ValueError, match="b.toml: not valid TOML"):
        identify(robot, [run], method="consistent", bounds=tmp_path / "b.toml")
    with pytest.raises(ValueError, match="method 'consistent' only"):
        identify(robot, [run], method="wls", bounds={"total_mass": 10.0})


def test_the_shipped_psm_bounds_file_reads():
    path = Path(__file__).resolve().parents[2] / "examples" / "dvrk-psm-bounds.toml"
    robot = dhdyn.load("dvrk-psm")
    bounds = Bounds.load(path, robot)
    assert bounds.total_mass == 20.0 and "yaw" in bounds.bodies
    # the file's own illustrative arm is inside its bounds
    assert bounds.check(robot.parameter_vector(), parameter_structure(robot)) == []
    # and the example is the shipped model's own table, as a --bounds file
    shipped = Bounds.of_robot(robot)
    assert (shipped.total_mass, shipped.bodies) == (bounds.total_mass, bounds.bodies)
    assert (shipped.drives, shipped.friction) == (bounds.drives, bounds.friction)
    # a range for each of the four drive parameters of every actuator and friction direction
    assert set(shipped.drives) == set(robot.actuators)
    assert set(shipped.friction) == {"blade1", "blade2", "jaw"}
    for ranges in [*shipped.drives.values(), *shipped.friction.values()]:
        assert set(ranges) == {"rotor_inertia", "viscous", "coulomb", "offset"}


# --- the robot file's own bounds ([identification.bounds]) ---------------------------------
PSM_FILE = Path(dhdyn.__file__).resolve().parent / "models" / "dvrk-psm.toml"


@pytest.fixture(scope="module")
def psm_run():
    """dvrk-psm on a random trajectory (the shipped file's parameters are the truth, inside
    its bounds): enough for every base parameter, nothing pins the unidentifiable directions."""
    robot = dhdyn.load("dvrk-psm")
    run, _ = simulated_run(robot, trajectory(robot, seed=3), 300, seed=9)
    return robot, run


def _independent_plausibility(fit, bounds: dict) -> list[str]:
    """What of ``bounds`` (the robot file's table) ``fit`` breaks, from the centre-of-mass form
    of each body (mass, com, inertia about the com) rather than the fit's own check: the
    ellipsoid holds the mass when the integral of 1 - sum_i (x_i - e_i)^2 / r_i^2 over the
    body is >= 0, i.e. m >= sum_i (S_ii + m (c_i - e_i)^2) / r_i^2 with S = tr(I)/2 - I the
    second moments about the com."""
    structure = parameter_structure(fit.source)
    bad, total = [], 0.0
    for name, k in structure.bodies:
        m, c, inertia = inertial_from_parameters(fit.parameters[k : k + 10])
        total += m
        b = bounds["bodies"].get(name, {})
        if "mass" in b and not b["mass"][0] * (1 - 1e-6) - 1e-9 <= m <= b["mass"][1] * (1 + 1e-6):
            bad.append(f"{name} mass {m}")
        if "ellipsoid_center" in b:
            S = np.sum(inertia[:3]) / 2 - np.asarray(inertia[:3])
            e, r = np.array(b["ellipsoid_center"]), np.array(b["ellipsoid_semi_axes"])
            need = float(np.sum((S + m * (np.asarray(c) - e) ** 2) / r**2))
            if need > m * (1 + 1e-5) + 1e-9:
                bad.append(f"{name} outside its ellipsoid ({need} > {m})")
    if total > bounds["total_mass"] * (1 + 1e-6):
        bad.append(f"total mass {total}")
    return bad


def test_the_consistent_fit_uses_the_robot_files_bounds_by_default(psm_run):
    """Without bounds the data leave the PSM's masses free along directions they cannot see
    (a several-hundred-kilogram arm, WPI's measured runs give the same); by default the fit
    keeps the shipped file's bounds, and says so."""
    robot, run = psm_run
    table = robot.model.identification_bounds
    assert table["total_mass"] == 20.0
    fit = identify(robot, [run], method="consistent")
    assert fit.info["bounds"]["source"] == f"{PSM_FILE} [identification.bounds]"
    assert fit.info["bounds"]["bodies"] == table["bodies"]
    assert _independent_plausibility(fit, table) == []
    free = identify(robot, [run], method="consistent", bounds=False)
    assert free.info["bounds"] is None and "bounds_broken" not in free.info
    assert _independent_plausibility(free, table) != []  # the bounds were doing something
    # least squares takes no bounds, and the file's are no error there
    assert identify(robot, [run], method="wls").info.get("bounds") is None


def test_where_the_bounds_are_inactive_the_fit_recovers_the_truth(psm_run):
    """The bounds only cut off what the data cannot see: the base parameters (all the data
    determine) are the truth within their uncertainty, as without bounds."""
    robot, run = psm_run
    truth = base_of(robot).values()
    for bounds in (None, False):
        fit = identify(robot, [run], method="consistent", prior="file", bounds=bounds)
        d = fit.values - truth
        assert float(d @ np.linalg.solve(fit.covariance, d)) < chi2.ppf(CHI2_LEVEL, len(truth))


def test_cli_default_replace_and_off(psm_run, tmp_path, capsys):
    """``dhdyn identify --method consistent``: the file's bounds by default, ``--bounds FILE``
    in their place (not merged with them), ``--no-bounds`` none; identification.json says
    which, and the identified robot file keeps the table."""
    robot, run = psm_run
    run.save(tmp_path / "run.npz", robot.coordinates)
    (tmp_path / "tight.toml").write_text("total_mass = 3.0\n")  # the truth has 4.9 kg
    structure = parameter_structure(robot)
    reports = {}
    for name, extra in (("default", []), ("tight", ["--bounds", str(tmp_path / "tight.toml")])):
        out = tmp_path / name
        args = ["identify", "dvrk-psm", str(tmp_path / "run.npz"), "--method", "consistent"]
        assert main([*args, *extra, "-o", str(out)]) == 0
        reports[name] = json.loads((out / "identification.json").read_text())
        printed = capsys.readouterr().out
        if name == "default":  # the terminal's table names the file, not its folder
            assert f"from {PSM_FILE.name} [identification.bounds]" in printed
            assert str(PSM_FILE.parent) not in printed
    out = tmp_path / "off"
    args = ["identify", "dvrk-psm", str(tmp_path / "run.npz"), "--method", "consistent"]
    assert main([*args, "--no-bounds", "-o", str(out)]) == 0
    assert json.loads((out / "identification.json").read_text())["bounds"] is None
    assert "plausibility bounds: none" in (out / "identification.md").read_text()

    default = reports["default"]["bounds"]
    assert default["source"] == f"{PSM_FILE} [identification.bounds]"
    assert default["total_mass"] == 20.0 and default["broken"] == []
    assert default["bodies"] == robot.model.identification_bounds["bodies"]
    md = (tmp_path / "default" / "identification.md").read_text()
    assert markdown_text(f"plausibility bounds: from {PSM_FILE} [identification.bounds]") in md
    tight = reports["tight"]["bounds"]
    assert tight["source"] == str(tmp_path / "tight.toml")
    assert (tight["total_mass"], tight["bodies"], tight["broken"]) == (3.0, {}, [])
    identified = dhdyn.load(tmp_path / "tight" / "identified.toml")
    masses = identified.parameter_vector()[[k for _, k in structure.bodies]]
    assert masses.sum() <= 3.0 * (1 + 1e-6)
    # the identified file carries the source file's table, read back the same
    assert identified.model.identification_bounds == robot.model.identification_bounds


def test_cli_bounds_options_exclude_each_other(psm_run, tmp_path):
    args = ["identify", "dvrk-psm", "run.npz", "--bounds", "b.toml", "--no-bounds"]
    with pytest.raises(SystemExit):
        main(args)


BAD_TABLES = [
    ("mass = [0.5, 8.0]", "mass = [0.5, nan]", "bodies.yaw.mass", "must be a list of 2 numbers"),
    ("mass = [0.5, 8.0]", "mass = [8.0, 0.5]", "bodies.yaw.mass", "need 0 <= lo <= hi"),
    ("mass = [0.5, 8.0]", 'mass = "8"', "bodies.yaw.mass", "must be a list of 2 numbers"),
    ("mass = [0.5, 8.0]", "mass = [0.5, 1e300]", "bodies.yaw.mass", "past 1e+09"),
    ("mass = [0.5, 8.0]", "mass = [0.5, true]", "bodies.yaw.mass", "list of 2 numbers"),
    ("total_mass = 20.0", "total_mass = inf", "total_mass", "a positive number up to"),
    ("total_mass = 20.0", "total_mass = 0.5", "total_mass", "lower mass bounds add up"),
    ("total_mass = 20.0", "total_mass = [20]", "total_mass", "a positive number"),
    (
        "ellipsoid_semi_axes = [0.3, 0.3, 0.4]",
        "ellipsoid_semi_axes = [0.3, 0.3, -0.4]",
        "bodies.yaw.ellipsoid_semi_axes",
        "at least 1e-06 m",
    ),
    (
        "ellipsoid_center = [0.0, -0.05, 0.25]",
        "ellipsoid_center = [\"__import__('os')\", 0, 0]",
        "bodies.yaw.ellipsoid_center",
        "must be a list of 3 numbers",
    ),
    (
        "ellipsoid_center = [0.0, -0.05, 0.25]",
        "com_min = [0, 0, 0]\nellipsoid_center = [0.0, -0.05, 0.25]",
        "bodies.yaw",
        "com_min and com_max go together",
    ),
    (
        "[identification.bounds.bodies.pitch_top]",
        "[identification.bounds.bodies.nosuch]",
        "bodies.nosuch",
        "no body of that name",
    ),
    # a row without a body (the instrument's) is no body either
    (
        "[identification.bounds.bodies.pitch_top]",
        "[identification.bounds.bodies.roll]",
        "bodies.roll",
        "no body of that name",
    ),
    ("total_mass = 20.0", "total_mass = 20.0\ndensity = 1.0", "", "unknown key 'density'"),
    (
        "[identification.bounds.bodies.pitch_top]\nmass = [0.0, 2.0]",
        "[identification.bounds.bodies.pitch_top]\nmass = [0.0, 2.0]\nvolume = 1",
        "bodies.pitch_top.volume",
        "unknown key",
    ),
]


@pytest.mark.parametrize(("old", "new", "key", "match"), BAD_TABLES)
def test_bad_robot_file_bounds(tmp_path, old, new, key, match):
    """One clear error naming the file and the key; nothing of it executed."""
    text = PSM_FILE.read_text()
    assert text.count(old) == 1, old
    path = tmp_path / "psm.toml"
    path.write_text(text.replace(old, new))
    with pytest.raises(RobotFileError) as err:
        dhdyn.load(path)
    field = "identification.bounds" + (f".{key}" if key else "")
    assert str(err.value).startswith(f"{path.name}: field '{field}': ")
    assert match in str(err.value)


@pytest.mark.parametrize(
    ("value", "key", "match"),
    [
        (1, "identification", "takes [identification.bounds] and effort_lag"),
        ({"prior": 1.0}, "identification", "takes [identification.bounds] and effort_lag"),
        ({"bounds": [20.0]}, "identification.bounds", "must be a table"),
        ({"bounds": {"bodies": 3}}, "identification.bounds.bodies", "must be a table"),
        ({"bounds": {"bodies": {"joint2": [1]}}}, "identification.bounds.bodies.joint2", "a table"),
    ],
)
def test_identification_table_types(tmp_path, value, key, match):
    """Wrong types, written by the robot-file writer into a small arm's file."""
    import tomllib

    from dhdyn.io.robot_file_write import dumps

    data = tomllib.loads((PSM_FILE.parent / "planar-2r.toml").read_text())
    data["identification"] = value
    path = tmp_path / "arm.toml"
    path.write_text(dumps(data))
    with pytest.raises(RobotFileError) as err:
        dhdyn.load(path)
    assert str(err.value).startswith(f"{path.name}: field '{key}': ") and match in str(err.value)


def test_drive_ranges_hold_on_the_result(psm_run):
    """A range per drive parameter ([drives.NAME], [friction.NAME]): one that excludes the
    truth (m3's viscous friction is 1.2 N s/m) holds on the result, read by the parameter's
    name from robot.parameters; one that contains the truth leaves it where the data put it."""
    robot, run = psm_run
    names = list(robot.parameters)
    data = {
        "drives": {"m3": {"viscous": [0.0, 0.6]}, "m1": {"offset": [-1.0, 1.0]}},
        "friction": {"jaw": {"coulomb": [0.0, 0.01]}},
    }
    fit = identify(robot, [run], method="consistent", bounds=data)
    assert fit.info["bounds_broken"] == []
    assert fit.info["bounds"]["drives"]["m3"] == {"viscous": [0.0, 0.6]}
    assert fit.parameters[names.index("m3.viscous")] <= 0.6 * (1 + 1e-6)
    assert -1.0 <= fit.parameters[names.index("m1.offset")] <= 1.0
    assert 0.0 <= fit.parameters[names.index("friction.jaw.coulomb")] <= 0.01 * (1 + 1e-6)
    free = identify(robot, [run], method="consistent", bounds=False)
    assert free.parameters[names.index("m3.viscous")] > 0.6  # the range was doing something


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ({"drives": {"m9": {"viscous": [0, 1]}}}, r"drives.m9: no actuator of that name"),
        ({"friction": {"nosuch": {"viscous": [0, 1]}}}, r"friction.nosuch: no friction of"),
        ({"drives": {"m1": {"viscous": [1, 0]}}}, r"drives.m1.viscous: need lo <= hi"),
        ({"drives": {"m1": {"viscous": [-2, -1]}}}, r"hi must be >= 0"),
        ({"drives": {"m1": {"damping": [0, 1]}}}, r"drives.m1.damping: unknown key"),
        ({"drives": {"m1": {"offset": 1.0}}}, r"drives.m1.offset: must be \[lo, hi\]"),
        ({"drives": [1]}, r"drives: must be a table"),
    ],
)
def test_bad_drive_ranges(data, match):
    with pytest.raises(ValueError, match=match):
        Bounds.from_data(data, dhdyn.load("dvrk-psm"))


def test_drive_ranges_in_the_robot_file(tmp_path):
    text = PSM_FILE.read_text()
    start, end = text.index("\n# Drives (actuator side"), text.index("\n[constants]\n")
    text = text[:start] + text[end:]  # the shipped file without its own drive ranges
    table = "[identification.bounds.drives.m3]\nviscous = [0.0, 2.0]\n\n[constants]\n"
    path = tmp_path / "psm.toml"
    path.write_text(text.replace("[constants]\n", table, 1))
    assert dhdyn.load(path).model.identification_bounds["drives"] == {"m3": {"viscous": [0.0, 2.0]}}
    path.write_text(text.replace("[constants]\n", table.replace("m3", "m8"), 1))
    with pytest.raises(
        RobotFileError, match=r"field 'identification.bounds.drives.m8': no actuator"
    ):
        dhdyn.load(path)
