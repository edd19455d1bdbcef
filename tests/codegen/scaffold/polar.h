/* TEMPORARY hand-made scaffold of the C generator's API (polar). Do not edit. */
#ifndef POLAR_H
#define POLAR_H
#define polar_DOF 2
typedef struct {
    double l1;
    double l2;
    double m1;
    double m2;
    double I1xx;
    double I1yy;
    double I1zz;
    double I2xx;
    double I2yy;
    double I2zz;
    double gravity[3];
} polar_params;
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
