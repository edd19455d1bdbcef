"""A controller of your own: a plain function (t, q, qd) -> tau, run at a fixed 200 Hz step.

Run:  python examples/custom_controller.py

The planar 2R arm is driven by a hand-written PD law with gravity compensation towards a set
point; RK4 with a fixed step mimics a real-time control loop, and the adaptive RK45 run shows
how close the two are. A controller that misbehaves (here: NaN after 0.3 s) ends the run with
a SimulationError that names the time and keeps what was computed.
"""

from __future__ import annotations

import numpy as np

import dhdyn

robot = dhdyn.load("planar-2r")
target = np.array([0.8, -0.5])
kp, kd = 60.0, 12.0


def pd_gravity(t, q, qd):
    return kp * (target - q) + kd * (0.0 - qd) + robot.gravity_torques(q)


fixed = dhdyn.simulate(robot, 1.0, pd_gravity, method="rk4", dt=0.005)
adaptive = dhdyn.simulate(robot, 1.0, pd_gravity, dt=0.005)
print(fixed)
print("final q (rk4, 200 Hz):", fixed.q[-1])
print("final q (RK45):       ", adaptive.q[-1])
print(f"rk4 - RK45 at the end: {np.abs(fixed.q[-1] - adaptive.q[-1]).max():.1e} rad")


def faulty(t, q, qd):
    return np.full(2, np.nan) if t > 0.3 else pd_gravity(t, q, qd)


try:
    dhdyn.simulate(robot, 1.0, faulty, method="rk4", dt=0.005)
except dhdyn.SimulationError as err:
    print("error:", err)
    print(f"kept {len(err.result.t)} samples up to t = {err.result.t[-1]:.3f} s")
