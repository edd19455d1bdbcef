"""Computed-torque control of the da Vinci Xi arm along a quintic move.

Run:  python examples/simulate_davinci.py [OUTPUT_DIR]

Integrates the arm under inverse dynamics control, prints the tracking and RCM errors and
the energy balance, and writes the plots, a short animation and the run data.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

import dhdyn
from dhdyn.simulation import ComputedTorque, Quintic
from dhdyn.viz.animate import animate_run
from dhdyn.viz.plots import plot_run


def main(out: Path) -> None:
    robot = dhdyn.load("davinci-xi")
    reference = Quintic(q_start=[0.0, 0.0, 0.0], q_goal=[0.6, 0.4, 0.12], duration=1.0)
    controller = ComputedTorque(robot, reference, kp=100.0, kd=20.0)
    result = dhdyn.simulate(robot, 1.2, controller, dt=0.01)

    print(result)
    print(f"max tracking error   {np.abs(result.tracking_error).max():.2e} (rad or m)")
    print(f"max RCM error        {result.rcm_error.max():.2e} m")
    print(f"energy balance error {np.abs(result.energy_balance_error).max():.2e} J")

    out.mkdir(parents=True, exist_ok=True)
    for path in plot_run(result, robot, out):
        print("wrote", path)
    print("wrote", animate_run(result, robot, out / "animation.gif", frames=24))
    print("wrote", result.save(out / "run.csv"))


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path("dhdyn-out/examples/davinci"))
