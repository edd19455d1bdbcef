"""Logs as they come: layouts, mixed coordinate/actuator columns, WPI's PSM CSVs, ROS bags.

The mixed-space logs are written from a run in coordinates with the transmission of the
robot file applied the way the logger does it (WPI's run_robot_with_vel.py: inv(M) q,
inv(M) qd, M^T tau for the instrument's disks), and must read back as the same run.
"""

from __future__ import annotations

import numpy as np
import pytest
from identification_support import coupled_robot_text

import dhdyn
from dhdyn.identification import identify, load_run
from dhdyn.identification.layouts import layout_from

SAME = 1e-9  # relative agreement of a run read through the transmission
RATE = 200.0  # Hz, WPI's PSM logs
# WPI's M_motor2dvrk_q (main_psm.ipynb, run_robot_with_vel.py): the Large Needle Driver's
# coupling of wrist pitch, wrist yaw and jaw to the last three disks.
WPI_M = np.array([[1.0186, 0, 0], [-0.8306, 0.6089, 0.6089], [0, -1.2177, 1.2177]])


@pytest.fixture(scope="module")
def psm():
    return dhdyn.load("dvrk-psm")


def smooth_run(robot, samples=400, rate=RATE, seed=0, amplitude=0.4, t0=0.0):
    """Sinusoids around the middle of the limits, and efforts of the size of the limits."""
    rng = np.random.default_rng(seed)
    t = t0 + np.arange(samples) / rate
    q, qd, tau = (np.zeros((samples, robot.dof)) for _ in range(3))
    for j, c in enumerate(robot.coordinates):
        lim = robot.model.limits.get(c)
        lo, hi = (lim.lower, lim.upper) if lim and lim.lower is not None else (-1.0, 1.0)
        mid, half = (lo + hi) / 2, amplitude * (hi - lo) / 2
        w = 2 * np.pi * rng.uniform(0.3, 1.2)
        phase = rng.uniform(0, 2 * np.pi)
        q[:, j] = mid + half * np.sin(w * t + phase)
        qd[:, j] = half * w * np.cos(w * t + phase)
        effort = lim.effort if lim and lim.effort else 1.0
        tau[:, j] = 0.3 * effort * np.sin(2 * w * t) + rng.normal(0, 0.01 * effort, samples)
    return t, q, qd, tau


def write_wpi(path, robot, q, qd, tau, roll_as_disk=False):
    """A log as WPI's run_robot_with_vel.py writes it: 21 columns, no header."""
    A = robot.coordinates_from_actuators
    m, md = q @ np.linalg.inv(A).T, qd @ np.linalg.inv(A).T
    tau_m = tau @ A
    pos = np.column_stack([q[:, :4], m[:, 4:]])
    vel = np.column_stack([qd[:, :4], md[:, 4:]])
    eff = np.column_stack([tau[:, :4], tau_m[:, 4:]])
    if roll_as_disk:
        pos[:, 3] = m[:, 3]
    np.savetxt(path, np.column_stack([pos, vel, eff]), delimiter=",", fmt="%.17g")
    return path


def close(a, b):
    np.testing.assert_allclose(a, b, rtol=0, atol=SAME * max(1.0, np.abs(b).max()))


def test_the_shipped_transmission_is_wpis_coupling(psm):
    A = psm.coordinates_from_actuators
    np.testing.assert_array_equal(A[4:, 4:], WPI_M)
    np.testing.assert_array_equal(A[:4, 4:], 0)


def test_wpi_psm_log_reads_as_the_run_in_coordinates(psm, tmp_path):
    t, q, qd, tau = smooth_run(psm)
    path = write_wpi(tmp_path / "one_results.csv", psm, q, qd, tau)
    run = load_run(path, psm, layout="wpi-psm")
    close(run.t, t)
    close(run.q, q)
    close(run.qd, qd)
    close(run.tau, tau)
    assert run.qdd is None and run.name.endswith("one_results.csv")
    # the same as the data in coordinates, in dhdyn's own CSV
    from dhdyn.identification.data import Run

    plain = Run(t=t, q=q, qd=qd, tau=tau).save(tmp_path / "plain.csv", psm.coordinates)
    again = load_run(plain, psm)
    for key in ("t", "q", "qd", "tau"):
        close(getattr(run, key), getattr(again, key))


@pytest.fixture(scope="module")
def coupled(tmp_path_factory):
    """planar-2r with a coupled transmission (q2 = 0.5 m1 + 0.8 m2) and actuator friction."""
    path = tmp_path_factory.mktemp("robots") / "coupled.toml"
    path.write_text(coupled_robot_text())
    return dhdyn.load(path)


def test_a_mixed_space_log_gives_the_same_fit(coupled, tmp_path):
    """q1 logged as the coordinate, the other column as actuator m2 (which q1 and q2 move)."""
    from identification_support import simulated_run, trajectory

    robot = coupled
    A = robot.coordinates_from_actuators
    run, _ = simulated_run(robot, trajectory(robot, seed=3), 300, seed=3)
    m, md, mdd = (getattr(run, k) @ np.linalg.inv(A).T for k in ("q", "qd", "qdd"))
    tau_m = run.tau @ A
    cols = {"t": run.t}
    cols.update({"q_q1": run.q[:, 0], "qd_q1": run.qd[:, 0], "qdd_q1": run.qdd[:, 0]})
    cols.update({"q_m2": m[:, 1], "qd_m2": md[:, 1], "qdd_m2": mdd[:, 1]})
    cols.update({"tau_m2": tau_m[:, 1], "tau_q1": run.tau[:, 0]})
    path = tmp_path / "mixed.csv"
    data = np.column_stack(list(cols.values()))
    np.savetxt(path, data, delimiter=",", header=",".join(cols), comments="", fmt="%.17g")
    mixed = load_run(path, robot)
    for key in ("q", "qd", "qdd", "tau"):
        close(getattr(mixed, key), getattr(run, key))
    a = identify(robot, [mixed], method="ols")
    b = identify(robot, [run], method="ols")
    np.testing.assert_allclose(a.values, b.values, rtol=0, atol=SAME * np.abs(b.values).max())
    # the same columns, every one read as if in coordinates, is a different (wrong) run
    assert np.abs(m[:, 1] - run.q[:, 1]).max() > 0.1


def test_a_layout_file_and_inline_text(psm, tmp_path):
    t, q, qd, tau = smooth_run(psm, rate=500.0)
    A = psm.coordinates_from_actuators
    tau_m = tau @ A
    # space-separated, a time column in milliseconds, efforts all in actuator space, degrees
    data = np.column_stack([t * 1000, np.rad2deg(q[:, 0]), q[:, 1:], tau_m])
    path = tmp_path / "log.txt"
    np.savetxt(path, data, delimiter=" ", fmt="%.17g", header="a comment line")
    spec = tmp_path / "layout.toml"
    lines = [
        'format = "csv"',
        'delimiter = " "',
        "time = {column = 1, scale = 0.001}",
        "[position]",
        "yaw = {column = 2, scale = 0.017453292519943295}",
        *(f"{c} = {j + 3}" for j, c in enumerate(psm.coordinates[1:])),
        "[effort]",
        *(f"{a} = {k + 9}" for k, a in enumerate(psm.actuators)),
    ]
    spec.write_text("\n".join(lines) + "\n")
    run = load_run(path, psm, layout=spec)
    close(run.t, t)
    close(run.q, q)
    close(run.tau, tau)
    inline = ", ".join(
        [
            "rate = 500",
            "position = {"
            + ", ".join(f"{c} = {j + 1}" for j, c in enumerate(psm.coordinates))
            + "}",
            "effort = {" + ", ".join(f"{c} = {j + 8}" for j, c in enumerate(psm.coordinates)) + "}",
        ]
    )
    np.savetxt(tmp_path / "h.csv", np.column_stack([q, tau]), delimiter=",", fmt="%.17g")
    run = load_run(tmp_path / "h.csv", psm, layout=inline)
    close(run.q, q)
    close(run.t, t)


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("no-such-layout", "neither a built-in layout"),
        ("rate = 200, position = {q1 = 0}, effort = {q1 = 2}", "counted from 1"),
        ("rate = 200, position = {q1 = 1}", r"no \[effort\] table"),
        ("position = {q1 = 1}, effort = {q1 = 2}", "neither rate"),
        ("rate = 200, position = {q1 = 'a'}, effort = {q1 = 2}", "need header = true"),
        ("rate = 200, rows = 3", "unknown key 'rows'"),
        ("rate = -1, position = {q1 = 1}, effort = {q1 = 2}", "rate must be a positive"),
        ("rate = 200, position = {q1 = {column = 1, scale = 0}}, effort = {q1 = 2}", "non-zero"),
        ("rate = 200 position", "not a layout"),
    ],
)
def test_bad_layouts(spec, message):
    with pytest.raises(ValueError, match=message):
        layout_from(spec)


def test_layout_errors_against_the_robot_and_the_file(psm, tmp_path):
    path = tmp_path / "log.csv"
    np.savetxt(path, np.zeros((5, 14)), delimiter=",")
    with pytest.raises(ValueError, match="has no coordinate or actuator 'q9'"):
        load_run(path, psm, layout="rate = 100, position = {q9 = 1}, effort = {yaw = 2}")
    pos = ", ".join(f"{c} = {j + 1}" for j, c in enumerate(psm.coordinates))
    with pytest.raises(ValueError, match=r"log.csv: no effort of pitch, .*jaw: give a column"):
        load_run(path, psm, layout=f"rate = 100, position = {{{pos}}}, effort = {{yaw = 9}}")
    with pytest.raises(ValueError, match="column 3 is given twice"):
        load_run(path, psm, layout=f"rate = 100, position = {{{pos}}}, effort = {{yaw = 3}}")
    eff = ", ".join(f"{c} = {j + 8}" for j, c in enumerate(psm.coordinates[:6]))
    with pytest.raises(ValueError, match="effort columns of roll, m4 are not independent"):
        load_run(path, psm, layout=f"rate = 100, position = {{{pos}}}, effort = {{{eff}, m4 = 14}}")
    with pytest.raises(
        ValueError, match="has 14 columns, but layout wpi-psm puts the effort of yaw in column 15"
    ):
        load_run(path, psm, layout="wpi-psm")
    # an NPZ names its arrays: a layout does not apply to it
    np.savez(tmp_path / "r.npz", t=[0, 0.01], q=np.zeros((2, 7)) + 0.1, tau=np.zeros((2, 7)))
    assert load_run(tmp_path / "r.npz", psm, layout="wpi-psm").q.shape == (2, 7)


def test_roll_in_disk_space_is_named(psm, tmp_path):
    """WPI's roll column is the joint; a log (or a layout) with it in disk space is flagged."""
    t, q, qd, tau = smooth_run(psm)
    # the position column holds the disk, the velocity column the joint: not a derivative
    path = write_wpi(tmp_path / "disk.csv", psm, q, qd, tau, roll_as_disk=True)
    with pytest.warns(dhdyn.RunFileWarning, match=r"velocity of roll is -1.563 times .*actuator"):
        load_run(path, psm, layout="wpi-psm")
    # every roll column is the joint but the layout maps it through the disk (issue 20: all
    # seven through the transmission): roll ends outside its limits, as the joint it fits
    q[:, 3] = 3.5 * np.sin(2 * np.pi * 0.5 * t)
    qd[:, 3] = 3.5 * np.pi * np.cos(2 * np.pi * 0.5 * t)
    path = write_wpi(tmp_path / "joint.csv", psm, q, qd, tau)
    spec = layout_from("wpi-psm")
    columns = dict(spec.columns)
    for quantity in ("position", "velocity", "effort"):
        table = dict(columns[quantity])
        table["m4"] = table.pop("roll")
        columns[quantity] = table
    spec = type(spec)(**{**spec.__dict__, "columns": columns, "name": "all-disks"})
    with pytest.warns(dhdyn.RunFileWarning, match=r"roll reaches .*read as roll itself"):
        load_run(path, psm, layout=spec)


# --- ROS bags ------------------------------------------------------------------------------
rosbags = pytest.importorskip("rosbags")


def joint_states(typestore, t, names, q, qd, tau):
    State = typestore.types["sensor_msgs/msg/JointState"]
    Header = typestore.types["std_msgs/msg/Header"]
    Time = typestore.types["builtin_interfaces/msg/Time"]
    out = []
    for k, tk in enumerate(t):
        ns = int(round(tk * 1e9)) + 1_700_000_000 * 10**9
        stamp = Time(sec=ns // 10**9, nanosec=ns % 10**9)
        header = (
            Header(stamp=stamp, frame_id="")
            if "seq" not in Header.__dataclass_fields__
            else Header(seq=k, stamp=stamp, frame_id="")
        )
        out.append(
            (
                ns,
                State(
                    header=header, name=list(names), position=q[k], velocity=qd[k], effort=tau[k]
                ),
            )
        )
    return out


def write_bag(path, kind, topics):
    """topics: {topic: (t, names, q, qd, tau)}; kind: 'ros1', 'mcap' or 'sqlite3'."""
    from rosbags.typesys import Stores, get_typestore

    msgtype = "sensor_msgs/msg/JointState"
    if kind == "ros1":
        from rosbags.rosbag1 import Writer

        store = get_typestore(Stores.ROS1_NOETIC)
        with Writer(path) as w:
            for topic, data in topics.items():
                conn = w.add_connection(topic, msgtype, typestore=store)
                for ns, msg in joint_states(store, *data):
                    w.write(conn, ns, store.serialize_ros1(msg, msgtype))
        return path
    from rosbags.rosbag2 import StoragePlugin, Writer

    store = get_typestore(Stores.ROS2_HUMBLE)
    plugin = StoragePlugin.MCAP if kind == "mcap" else StoragePlugin.SQLITE3
    with Writer(path, version=9, storage_plugin=plugin) as w:
        for topic, data in topics.items():
            conn = w.add_connection(topic, msgtype, typestore=store)
            for ns, msg in joint_states(store, *data):
                w.write(conn, ns, store.serialize_cdr(msg, msgtype))
    return path


@pytest.mark.parametrize("kind", ["ros1", "mcap", "sqlite3"])
def test_ros_bags_of_joint_states(psm, tmp_path, kind):
    """The dVRK's topics: the arm's measured_js (its own joint names) and the jaw's."""
    t, q, qd, tau = smooth_run(psm, samples=120)
    arm = [
        "outer_yaw",
        "outer_pitch",
        "outer_insertion",
        "outer_roll",
        "outer_wrist_pitch",
        "outer_wrist_yaw",
    ]
    topics = {
        "/PSM1/measured_js": (t, arm, q[:, :6], qd[:, :6], tau[:, :6]),
        "/PSM1/jaw/measured_js": (t, ["jaw"], q[:, 6:], qd[:, 6:], tau[:, 6:]),
    }
    path = write_bag(tmp_path / ("run.bag" if kind == "ros1" else "run"), kind, topics)
    names = ", ".join(f'{a} = "{c}"' for a, c in zip(arm, psm.coordinates, strict=False))
    run = load_run(path, psm, layout=f"format = 'ros', names = {{{names}}}")
    close(run.t, t)
    close(run.q, q)
    close(run.qd, qd)
    close(run.tau, tau)
    if kind != "ros1":  # the storage file itself, not its folder
        storage = next(p for p in path.iterdir() if p.suffix in (".mcap", ".db3"))
        close(load_run(storage, psm, layout=f"format = 'ros', names = {{{names}}}").q, q)


def test_the_dvrk_psm_ros_layout(psm, tmp_path):
    """The dVRK's own topics and joint names; its setpoints (the same names) are left out."""
    t, q, qd, tau = smooth_run(psm, samples=60)
    arm = [f"outer_{c}" for c in psm.coordinates[:6]]
    topics = {
        "/PSM2/measured_js": (t, arm, q[:, :6], qd[:, :6], tau[:, :6]),
        "/PSM2/jaw/measured_js": (t, ["jaw"], q[:, 6:], qd[:, 6:], tau[:, 6:]),
        "/PSM2/setpoint_js": (t, arm, 0 * q[:, :6], 0 * qd[:, :6], 0 * tau[:, :6]),
    }
    path = write_bag(tmp_path / "psm2", "mcap", topics)
    run = load_run(path, psm, layout="dvrk-psm-ros")
    close(run.q, q)
    close(run.tau, tau)
    with pytest.raises(ValueError, match="yaw is on two topics"):
        load_run(path, psm, layout="format = 'ros', names = {outer_yaw = 'yaw'}")


def test_ros_bag_topics_by_name_and_in_actuator_space(psm, tmp_path):
    """Disks logged as actuators m5-m7 by name, on a second topic at other times."""
    t, q, qd, tau = smooth_run(psm, samples=200)
    # the disks sampled half a period later (the same motion): interpolated onto the arm's
    t2, q2, qd2, tau2 = smooth_run(psm, samples=200, t0=0.5 / RATE)
    A = psm.coordinates_from_actuators
    m, md = q2 @ np.linalg.inv(A).T, qd2 @ np.linalg.inv(A).T
    topics = {
        "/arm": (t, list(psm.coordinates[:4]), q[:, :4], qd[:, :4], tau[:, :4]),
        "/disks": (t2, ["m5", "m6", "m7"], m[:, 4:], md[:, 4:], (tau2 @ A)[:, 4:]),
        "/other": (t, ["gripper"], q[:, :1], qd[:, :1], tau[:, :1]),
    }
    path = write_bag(tmp_path / "run.bag", "ros1", topics)
    run = load_run(path, psm)
    assert run.t[0] >= t2[0] - 1e-12  # the overlap of the topics only
    # linear interpolation of smooth signals at 200 Hz: close, not exact
    k = np.searchsorted(t, run.t[0])
    np.testing.assert_allclose(run.q[:, :4], q[k : k + len(run), :4], atol=1e-12)
    assert np.abs(run.q[:, 4:] - q[k : k + len(run), 4:]).max() < 1e-3
    with pytest.raises(ValueError, match="no JointState topic '/none'"):
        load_run(path, psm, layout="format = 'ros', topics = ['/none']")
    with pytest.raises(ValueError, match="no position of wrist_pitch, wrist_yaw, jaw"):
        load_run(path, psm, layout="format = 'ros', topics = ['/arm']")


def test_ros_bag_errors(psm, tmp_path):
    t, q, qd, tau = smooth_run(psm, samples=30)
    q[11, 2] = np.nan
    path = write_bag(tmp_path / "nan.bag", "ros1", {"/js": (t, psm.coordinates, q, qd, tau)})
    with pytest.raises(
        ValueError,
        match=r"nan.bag: topic /js, message 12, joint insertion: "
        "position is NaN",
    ):
        load_run(path, psm)
    path = write_bag(
        tmp_path / "x.bag", "ros1", {"/js": (t, ["a", "b"], q[:, :2], qd[:, :2], tau[:, :2])}
    )
    with pytest.raises(ValueError, match=r"no joint of the JointState topics .*\(joints: a, b\)"):
        load_run(path, psm)
    (tmp_path / "bad.bag").write_bytes(b"not a bag")
    with pytest.raises(ValueError, match="bad.bag: not a readable ROS bag"):
        load_run(tmp_path / "bad.bag", psm)


def test_cli_identify_reads_runs_and_validation_with_the_layout(tmp_path, capsys):
    """`dhdyn identify ... --layout TEXT --validate RUN`: both runs read through the layout."""
    from identification_support import simulated_run, trajectory

    from dhdyn.cli.main import main

    robot = dhdyn.load("planar-2r")
    paths = []
    for seed in (1, 2):
        run, _ = simulated_run(robot, trajectory(robot, seed=seed), 300, seed=seed)
        path = tmp_path / f"log{seed}.csv"
        np.savetxt(path, np.column_stack([run.q, run.qd, run.qdd, run.tau]), delimiter=",")
        paths.append(str(path))
    rate = 300 / 6.0
    layout = (
        f"rate = {rate}, position = {{q1 = 1, q2 = 2}}, velocity = {{q1 = 3, q2 = 4}}, "
        "acceleration = {q1 = 5, q2 = 6}, effort = {q1 = 7, q2 = 8}"
    )
    out = tmp_path / "out"
    code = main(
        [
            "identify",
            "planar-2r",
            paths[0],
            "--layout",
            layout,
            "--validate",
            paths[1],
            "--method",
            "ols",
            "-o",
            str(out),
        ]
    )
    assert code == 0
    assert "relative error" in capsys.readouterr().out
    code = main(["identify", "planar-2r", paths[0], "--layout", "no-such", "-o", str(out)])
    assert code == 1
    assert "neither a built-in layout" in capsys.readouterr().err


def test_a_bag_runs_no_code_from_its_own_definitions(psm, tmp_path, monkeypatch):
    """rosbags turns a bag's message definitions into Python code; dhdyn never registers them
    (JointState is read with rosbags' shipped definition), and a bag whose JointState is not
    the standard one is refused."""
    from rosbags.typesys.store import Typestore

    t, q, qd, tau = smooth_run(psm, samples=20)
    path = write_bag(tmp_path / "a.bag", "ros1", {"/js": (t, psm.coordinates, q, qd, tau)})
    ros2 = write_bag(tmp_path / "b", "mcap", {"/js": (t, psm.coordinates, q, qd, tau)})

    def refuse(self, typs):
        raise AssertionError("a bag's definitions were registered")

    monkeypatch.setattr(Typestore, "register", refuse)
    close(load_run(path, psm).q, q)
    close(load_run(ros2, psm).q, q)
    monkeypatch.undo()

    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS1_NOETIC)
    msgdef, _ = store.generate_msgdef("sensor_msgs/msg/JointState")
    odd = tmp_path / "odd.bag"
    with Writer(odd) as w:
        conn = w.add_connection(
            "/js", "sensor_msgs/msg/JointState", msgdef=msgdef + "\nint32 extra\n", md5sum="0" * 32
        )
        for ns, msg in joint_states(store, t, psm.coordinates, q, qd, tau):
            w.write(conn, ns, store.serialize_ros1(msg, "sensor_msgs/msg/JointState"))
    with pytest.raises(
        ValueError, match="odd.bag: topic /js: its sensor_msgs/JointState is not the"
    ):
        load_run(odd, psm)
