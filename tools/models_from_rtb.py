"""Write the common arms' robot files from the Robotics Toolbox's DH models (provenance tool).

Run once by hand (``python tools/models_from_rtb.py``): it reads ``rtb.models.DH.<Model>()``
-- kinematics, link masses, centres of mass, inertia tensors about the centre of mass, joint
limits, tool -- and writes ``src/dhdyn/models/<name>.toml`` with the sources the toolbox cites.
Motor inertias (Jm, G), friction (B, Tc) are drive terms, left out. The shipped files are the
output, reviewed; the tests compare them with the toolbox again (tests/test_common_arms.py).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import roboticstoolbox as rtb

OUT = Path(__file__).resolve().parent.parent / "src" / "dhdyn" / "models"
TOOLBOX = (
    "P. Corke, Robotics Toolbox for Python (roboticstoolbox-python 1.x), "
    "roboticstoolbox.models.DH.{cls}"
)

ARMS = {
    "stanford": (
        "Stanford",
        "Stanford arm (Scheinman): five revolute joints and a prismatic third joint, standard DH",
        "Kinematics from R. Paul, 'Modelling, trajectory calculation and servoing of a computer "
        "controlled arm', Stanford AIM-177 (1972); dynamics from R. Paul, 'Robot manipulators: "
        "mathematics, programming and control' (MIT Press, 1981), as in {toolbox}. Motor "
        "(armature) inertias Jm of the toolbox are drive terms and are left out.",
    ),
    "panda": (
        "Panda",
        "Franka Emika Panda, seven revolute joints, modified (Craig) DH, with the flange and "
        "the hand's tool offset",
        "Kinematics: Franka Emika, 'Robot and interface specifications' "
        "(frankaemika.github.io/docs/control_parameters.html); link masses, centres of mass and "
        "inertias as in {toolbox} (identified values of C. Gaz, M. Cognetti, A. Oliva, P. "
        "Robuffo Giordano, A. De Luca, 'Dynamic identification of the Franka Emika Panda robot "
        "with retrieval of feasible parameters using penalty-based optimization', IEEE RA-L "
        "4(4), 2019). The tool is the toolbox's: 0.103 m along z, turned by -pi/4.",
    ),
    "ur5": (
        "UR5",
        "Universal Robots UR5, six revolute joints, standard DH",
        "Universal Robots, 'Parameters for calculations of kinematics and dynamics' "
        "(universal-robots.com/articles/ur/"
        "parameters-for-calculations-of-kinematics-and-dynamics): "
        "DH, link masses and centres of mass, as in {toolbox}. Universal Robots publishes no "
        "inertia tensors: the links are point masses at their centres of mass (inertia zero), "
        "as in the toolbox.",
    ),
    "ur10": (
        "UR10",
        "Universal Robots UR10, six revolute joints, standard DH",
        "Universal Robots, 'Parameters for calculations of kinematics and dynamics' "
        "(universal-robots.com/articles/ur/"
        "parameters-for-calculations-of-kinematics-and-dynamics): "
        "DH, link masses and centres of mass; inertia tensors as in {toolbox} (the last link's "
        "Ixx is zero there, kept).",
    ),
    "kuka-lwr4": (
        "LWR4",
        "KUKA LWR IV, seven revolute joints, standard DH, with the toolbox's tool offset",
        "Kinematics from A. De Luca, 'Robotics 1: DH frames of the KUKA LWR4' "
        "(diag.uniroma1.it/~deluca/rob1_en/09_Exercise_DH_KukaLWR4.pdf), as in {toolbox}. KUKA "
        "publishes no dynamic parameters for the LWR IV and the toolbox has none: masses and "
        "inertias are zero (kinematics only; its dynamics is all zero).",
    ),
    "abb-irb140": (
        "IRB140",
        "ABB IRB 140, six revolute joints, standard DH",
        "Kinematics: ABB, 'IRB 140 data sheet'; dynamics from the ARTE toolbox "
        "(A. Gil, github.com/4rtur1t0/ARTE, robots/ABB/IRB140/parameters.m), as in {toolbox}. "
        "Two unit slips of the toolbox are corrected here: the centres of mass of links 2 and 3 "
        "are ARTE's millimetres times 1e-3 (the toolbox multiplies link 2's by 1e3 and leaves "
        "link 3's in millimetres). Links 4 to 6 have no dynamic data in the toolbox or ARTE "
        "(zero).",
    ),
    "kuka-kr5": (
        "KR5",
        "KUKA KR5 arc, six revolute joints, standard DH",
        "Kinematics from the ARTE toolbox (A. Gil, github.com/4rtur1t0/ARTE, "
        "robots/KUKA/KR5_arc/parameters.m), as in {toolbox}. No dynamic parameters are "
        "published (neither ARTE nor the toolbox has them): masses and inertias are zero "
        "(kinematics only).",
    ),
}

CORRECTED_COM = {"abb-irb140": {1: 1e-6, 2: 1e-3}}
"""Per shipped name: link index -> factor applied to the toolbox's r (the unit slips above)."""


def num(v: float) -> str:
    v = float(v)
    if v == 0:
        return "0.0"
    for k in (1, 2, 3, 4, 6, 12):  # exact multiples of pi as pi/k
        for sign, s in ((1, ""), (-1, "-")):
            if v == sign * math.pi / k:
                return f'"{s}pi/{k}"' if k != 1 else f'"{s}pi"'
    return repr(round(v, 15)) if abs(v - round(v, 15)) < 1e-16 else repr(v)


def vec(values) -> str:
    return "[" + ", ".join(num(v) for v in values) + "]"


def rpy(R):
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])


def write(name: str) -> str:
    cls, description, source = ARMS[name]
    robot = getattr(rtb.models.DH, cls)()
    toolbox = TOOLBOX.format(cls=cls)
    modified = robot.mdh
    coords = [f"q{j + 1}" for j in range(robot.n)]
    lines = [
        f'name = "{name}"',
        f'description = "{description}"',
        f'source = "{source.format(toolbox=toolbox)}"',
        f'convention = "{"modified" if modified else "standard"}"',
        f"coordinates = {vec([])[:-1]}{', '.join(repr(c) for c in coords)}]".replace("'", '"'),
        "gravity = [0.0, 0.0, -9.81]",
        "",
    ]
    tool = robot.tool.A if robot.tool is not None else np.eye(4)
    if not np.allclose(tool, np.eye(4), atol=0):
        r = rpy(tool[:3, :3])
        lines += ["[tool]", f"xyz = {vec(tool[:3, 3])}", f"rpy = {vec(r)}", ""]
    base = robot.base.A
    if not np.allclose(base, np.eye(4), atol=0):
        lines += ["[base]", f"xyz = {vec(base[:3, 3])}", f"rpy = {vec(rpy(base[:3, :3]))}", ""]
    for j, link in enumerate(robot.links):
        if link.qlim is not None:
            lo, hi = link.qlim
            lines += [f"[limits.{coords[j]}]", f"position = [{float(lo)!r}, {float(hi)!r}]", ""]
    lines.append("[poses]")
    for k, v in robot.configs.items():
        inside = all(
            link.qlim is None or link.qlim[0] <= x <= link.qlim[1]
            for link, x in zip(robot.links, v, strict=True)
        )
        if inside:  # the toolbox's configurations inside the limits (Panda's qz is not)
            lines.append(f"{k} = {vec(v)}")
    lines.append("")
    for j, link in enumerate(robot.links):
        q = coords[j]
        off = float(link.offset)
        offset = (
            ""
            if off == 0
            else (f" + {num(off).strip(chr(34))}" if off > 0 else f" - {num(-off).strip(chr(34))}")
        )
        lines += ["[[joints]]", f'name = "joint{j + 1}"']
        if link.isprismatic:
            lines += ['type = "prismatic"', f'd = "{q}{offset}"', f"theta = {num(link.theta)}"]
        else:
            lines += ['type = "revolute"', f"d = {num(link.d)}", f'theta = "{q}{offset}"']
        lines += [f"a = {num(link.a)}", f"alpha = {num(link.alpha)}"]
        factor = CORRECTED_COM.get(name, {}).get(j, 1.0)
        I = np.asarray(link.I, dtype=float)
        if link.m or np.any(I):
            lines += [
                f"mass = {num(link.m)}",
                f"com = {vec(np.asarray(link.r, dtype=float) * factor)}",
                f"inertia = {vec([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]])}",
            ]
        lines.append("")
    text = "\n".join(lines)
    (OUT / f"{name}.toml").write_text(text, encoding="utf-8")
    return text


if __name__ == "__main__":
    for name in sys.argv[1:] or ARMS:
        write(name)
        print("wrote", name)
