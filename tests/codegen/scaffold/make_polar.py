# ruff: noqa: E501 -- temporary scaffold, C text
"""TEMPORARY scaffold: writes polar.h / polar.c following the C API contract of the C generator,
so that the compiled path can be developed before ``dhdyn.codegen.c`` lands. Delete afterwards."""

import sympy as sp

import dhdyn
from dhdyn.dynamics.symbolic import GRAVITY_SYMBOLS
from dhdyn.kinematics.symbolic import symbolic_frames

robot = dhdyn.load("polar")
model = robot.model
sym = robot.symbolic(constants="symbolic", gravity="symbolic")
dof = robot.dof
subs = {s: sp.Symbol(f"p->{n}") for n, s in model.constant_symbols.items()}
subs.update({g: sp.Symbol(f"p->gravity[{k}]") for k, g in enumerate(GRAVITY_SYMBOLS)})
qs = {s: sp.Symbol(f"q[{i}]") for i, s in enumerate(sym.q)}
qds = {s: sp.Symbol(f"qd[{i}]") for i, s in enumerate(sym.qd)}
qdds = {s: sp.Symbol(f"qdd[{i}]") for i, s in enumerate(sym.qdd)}
allsubs = {**subs, **qs, **qds, **qdds}
T = symbolic_frames(model)[-1]
p = T[:3, 3]
Jv = p.jacobian(sp.Matrix(sym.q))
Jw = sp.Matrix([[0, 0], [0, 0], [1, 0]])  # revolute about z0, then prismatic
J = Jv.col_join(Jw)


def body(name, entries, out):
    lines = []
    for k, e in enumerate(entries):
        e = sp.simplify(sp.sympify(e)).xreplace(allsubs)
        lines.append(f"    {out}[{k}] = {sp.ccode(e)};")
    return "\n".join(lines)


fields = "\n".join(f"    double {n};" for n in model.constants)
defaults = "\n".join(f"    p->{n} = {v!r};" for n, v in model.constants.items())
grav = "\n".join(f"    p->gravity[{k}] = {v!r};" for k, v in enumerate(model.gravity))
h = f"""/* TEMPORARY hand-made scaffold of the C generator's API (polar). Do not edit. */
#ifndef POLAR_H
#define POLAR_H
#define polar_DOF {dof}
typedef struct {{
{fields}
    double gravity[3];
}} polar_params;
void polar_default_params(polar_params *p);
void polar_inverse_dynamics(const polar_params *p, const double *q, const double *qd, const double *qdd, double *tau);
void polar_mass_matrix(const polar_params *p, const double *q, double *B);
void polar_coriolis_matrix(const polar_params *p, const double *q, const double *qd, double *C);
void polar_velocity_torques(const polar_params *p, const double *q, const double *qd, double *phi);
void polar_gravity_torques(const polar_params *p, const double *q, double *g);
void polar_forward_kinematics(const polar_params *p, const double *q, double *T);
void polar_jacobian(const polar_params *p, const double *q, double *J);
int polar_forward_dynamics(const polar_params *p, const double *q, const double *qd, const double *tau, double *qdd);
void polar_inverse_dynamics_batch(const polar_params *p, long n, const double *q, const double *qd, const double *qdd, double *tau);
void polar_mass_matrix_batch(const polar_params *p, long n, const double *q, double *B);
void polar_coriolis_matrix_batch(const polar_params *p, long n, const double *q, const double *qd, double *C);
void polar_velocity_torques_batch(const polar_params *p, long n, const double *q, const double *qd, double *phi);
void polar_gravity_torques_batch(const polar_params *p, long n, const double *q, double *g);
void polar_forward_kinematics_batch(const polar_params *p, long n, const double *q, double *T);
void polar_jacobian_batch(const polar_params *p, long n, const double *q, double *J);
int polar_forward_dynamics_batch(const polar_params *p, long n, const double *q, const double *qd, const double *tau, double *qdd);
#endif
"""
c = f"""/* TEMPORARY hand-made scaffold of the C generator's API (polar). Do not edit. */
#include <math.h>
#include "polar.h"
void polar_default_params(polar_params *p) {{
{defaults}
{grav}
}}
void polar_inverse_dynamics(const polar_params *p, const double *q, const double *qd, const double *qdd, double *tau) {{
{body("tau", list(sym.tau), "tau")}
}}
void polar_mass_matrix(const polar_params *p, const double *q, double *B) {{
{body("B", list(sym.B), "B")}
}}
void polar_coriolis_matrix(const polar_params *p, const double *q, const double *qd, double *C) {{
{body("C", list(sym.C), "C")}
}}
void polar_velocity_torques(const polar_params *p, const double *q, const double *qd, double *phi) {{
{body("phi", list(sym.phi), "phi")}
}}
void polar_gravity_torques(const polar_params *p, const double *q, double *g) {{
{body("g", list(sym.g), "g")}
}}
void polar_forward_kinematics(const polar_params *p, const double *q, double *T) {{
{body("T", list(T), "T")}
}}
void polar_jacobian(const polar_params *p, const double *q, double *J) {{
{body("J", list(J), "J")}
}}
int polar_forward_dynamics(const polar_params *p, const double *q, const double *qd, const double *tau, double *qdd) {{
    double B[4], h[2], zero[2] = {{0.0, 0.0}}, det;
    polar_mass_matrix(p, q, B);
    polar_inverse_dynamics(p, q, qd, zero, h);
    det = B[0] * B[3] - B[1] * B[2];
    if (!(det > 0.0)) return 1;
    qdd[0] = ( B[3] * (tau[0] - h[0]) - B[1] * (tau[1] - h[1])) / det;
    qdd[1] = (-B[2] * (tau[0] - h[0]) + B[0] * (tau[1] - h[1])) / det;
    return 0;
}}
#define BATCH1(F, NIN, NOUT) void polar_##F##_batch(const polar_params *p, long n, const double *q, double *out) \\
    {{ for (long i = 0; i < n; ++i) polar_##F(p, q + i * 2, out + i * (NOUT)); }}
#define BATCH2(F, NOUT) void polar_##F##_batch(const polar_params *p, long n, const double *q, const double *qd, double *out) \\
    {{ for (long i = 0; i < n; ++i) polar_##F(p, q + i * 2, qd + i * 2, out + i * (NOUT)); }}
BATCH1(mass_matrix, 2, 4)
BATCH1(gravity_torques, 2, 2)
BATCH1(forward_kinematics, 2, 16)
BATCH1(jacobian, 2, 12)
BATCH2(coriolis_matrix, 4)
BATCH2(velocity_torques, 2)
void polar_inverse_dynamics_batch(const polar_params *p, long n, const double *q, const double *qd, const double *qdd, double *tau)
    {{ for (long i = 0; i < n; ++i) polar_inverse_dynamics(p, q + i * 2, qd + i * 2, qdd + i * 2, tau + i * 2); }}
int polar_forward_dynamics_batch(const polar_params *p, long n, const double *q, const double *qd, const double *tau, double *qdd)
    {{ int bad = 0; for (long i = 0; i < n; ++i) bad |= polar_forward_dynamics(p, q + i * 2, qd + i * 2, tau + i * 2, qdd + i * 2); return bad; }}
"""
open("polar.h", "w").write(h)
open("polar.c", "w").write(c)
