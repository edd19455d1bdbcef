/* TEMPORARY hand-made scaffold of the C generator's API (polar). Do not edit. */
#include <math.h>
#include "polar.h"
void polar_default_params(polar_params *p) {
    p->l1 = 0.2;
    p->l2 = 0.25;
    p->m1 = 2.0;
    p->m2 = 1.0;
    p->I1xx = 0.01;
    p->I1yy = 0.01;
    p->I1zz = 0.005;
    p->I2xx = 0.008;
    p->I2yy = 0.008;
    p->I2zz = 0.002;
    p->gravity[0] = 0.0;
    p->gravity[1] = -9.81;
    p->gravity[2] = 0.0;
}
void polar_inverse_dynamics(const polar_params *p, const double *q, const double *qd, const double *qdd, double *tau) {
    tau[0] = p->I1yy*qdd[0] + p->I2yy*qdd[0] - p->gravity[0]*p->l1*p->m1*cos(q[0]) + p->gravity[0]*p->l2*p->m2*cos(q[0]) - p->gravity[0]*p->m2*q[1]*cos(q[0]) - p->gravity[1]*p->l1*p->m1*sin(q[0]) + p->gravity[1]*p->l2*p->m2*sin(q[0]) - p->gravity[1]*p->m2*q[1]*sin(q[0]) + pow(p->l1, 2)*p->m1*qdd[0] + pow(p->l2, 2)*p->m2*qdd[0] - 2*p->l2*p->m2*q[1]*qdd[0] - 2*p->l2*p->m2*qd[0]*qd[1] + p->m2*pow(q[1], 2)*qdd[0] + 2*p->m2*q[1]*qd[0]*qd[1];
    tau[1] = p->m2*(-p->gravity[0]*sin(q[0]) + p->gravity[1]*cos(q[0]) + p->l2*pow(qd[0], 2) - q[1]*pow(qd[0], 2) + qdd[1]);
}
void polar_mass_matrix(const polar_params *p, const double *q, double *B) {
    B[0] = p->I1yy + p->I2yy + pow(p->l1, 2)*p->m1 + pow(p->l2, 2)*p->m2 - 2*p->l2*p->m2*q[1] + p->m2*pow(q[1], 2);
    B[1] = 0;
    B[2] = 0;
    B[3] = p->m2;
}
void polar_coriolis_matrix(const polar_params *p, const double *q, const double *qd, double *C) {
    C[0] = p->m2*qd[1]*(-p->l2 + q[1]);
    C[1] = p->m2*qd[0]*(-p->l2 + q[1]);
    C[2] = p->m2*qd[0]*(p->l2 - q[1]);
    C[3] = 0;
}
void polar_velocity_torques(const polar_params *p, const double *q, const double *qd, double *phi) {
    phi[0] = 2*p->m2*qd[0]*qd[1]*(-p->l2 + q[1]);
    phi[1] = p->m2*pow(qd[0], 2)*(p->l2 - q[1]);
}
void polar_gravity_torques(const polar_params *p, const double *q, double *g) {
    g[0] = (p->gravity[0]*cos(q[0]) + p->gravity[1]*sin(q[0]))*(p->l1*p->m2 - p->l1*(p->m1 + p->m2) - p->m2*(-p->l2 + q[1]));
    g[1] = p->m2*(-p->gravity[0]*sin(q[0]) + p->gravity[1]*cos(q[0]));
}
void polar_forward_kinematics(const polar_params *p, const double *q, double *T) {
    T[0] = cos(q[0]);
    T[1] = 0;
    T[2] = sin(q[0]);
    T[3] = q[1]*sin(q[0]);
    T[4] = sin(q[0]);
    T[5] = 0;
    T[6] = -cos(q[0]);
    T[7] = -q[1]*cos(q[0]);
    T[8] = 0;
    T[9] = 1;
    T[10] = 0;
    T[11] = 0;
    T[12] = 0;
    T[13] = 0;
    T[14] = 0;
    T[15] = 1;
}
void polar_jacobian(const polar_params *p, const double *q, double *J) {
    J[0] = q[1]*cos(q[0]);
    J[1] = sin(q[0]);
    J[2] = q[1]*sin(q[0]);
    J[3] = -cos(q[0]);
    J[4] = 0;
    J[5] = 0;
    J[6] = 0;
    J[7] = 0;
    J[8] = 0;
    J[9] = 0;
    J[10] = 1;
    J[11] = 0;
}
int polar_forward_dynamics(const polar_params *p, const double *q, const double *qd, const double *tau, double *qdd) {
    double B[4], h[2], zero[2] = {0.0, 0.0}, det;
    polar_mass_matrix(p, q, B);
    polar_inverse_dynamics(p, q, qd, zero, h);
    det = B[0] * B[3] - B[1] * B[2];
    if (!(det > 0.0)) return 1;
    qdd[0] = ( B[3] * (tau[0] - h[0]) - B[1] * (tau[1] - h[1])) / det;
    qdd[1] = (-B[2] * (tau[0] - h[0]) + B[0] * (tau[1] - h[1])) / det;
    return 0;
}
#define BATCH1(F, NIN, NOUT) void polar_##F##_batch(const polar_params *p, long n, const double *q, double *out) \
    { for (long i = 0; i < n; ++i) polar_##F(p, q + i * 2, out + i * (NOUT)); }
#define BATCH2(F, NOUT) void polar_##F##_batch(const polar_params *p, long n, const double *q, const double *qd, double *out) \
    { for (long i = 0; i < n; ++i) polar_##F(p, q + i * 2, qd + i * 2, out + i * (NOUT)); }
BATCH1(mass_matrix, 2, 4)
BATCH1(gravity_torques, 2, 2)
BATCH1(forward_kinematics, 2, 16)
BATCH1(jacobian, 2, 12)
BATCH2(coriolis_matrix, 4)
BATCH2(velocity_torques, 2)
void polar_inverse_dynamics_batch(const polar_params *p, long n, const double *q, const double *qd, const double *qdd, double *tau)
    { for (long i = 0; i < n; ++i) polar_inverse_dynamics(p, q + i * 2, qd + i * 2, qdd + i * 2, tau + i * 2); }
int polar_forward_dynamics_batch(const polar_params *p, long n, const double *q, const double *qd, const double *tau, double *qdd)
    { int bad = 0; for (long i = 0; i < n; ++i) bad |= polar_forward_dynamics(p, q + i * 2, qd + i * 2, tau + i * 2, qdd + i * 2); return bad; }
