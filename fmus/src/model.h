/* Quadcopter rigid-body model (the paper's eq. 1-7): equations only, no FMI.
 *
 * State x[12] (the fleet layout of mission/fleet.py):
 *   0..2  x, y, z        position, world frame ENU (x East, y North, z Up)   [m]
 *   3..5  vx, vy, vz     velocity, world frame ENU                           [m/s]
 *   6..8  phi, theta, psi  ZYX Euler angles, body FLU, yaw from East CCW     [rad]
 *   9..11 p, q, r        body rates (FLU)                                    [rad/s]
 * Input u[4]: U1 total thrust [N]; U2, U3 roll/pitch commands [N] (times l gives N m);
 *   U4 yaw command [N m s] (times d [1/s] gives N m).
 */
#ifndef QUADCOPTER_MODEL_H
#define QUADCOPTER_MODEL_H

#define QC_NX 12
#define QC_NU 4

enum {
    QC_X = 0, QC_Y, QC_Z, QC_VX, QC_VY, QC_VZ,
    QC_PHI, QC_THETA, QC_PSI, QC_P, QC_Q, QC_R
};
enum { QC_U1 = 0, QC_U2, QC_U3, QC_U4 };

/* Largest RK4 substep [s]: a step h is cut into ceil(h / QC_MAX_SUBSTEP) equal substeps. */
#define QC_MAX_SUBSTEP 1e-3

/* A state component beyond this magnitude counts as a blown-up simulation. */
#define QC_STATE_LIMIT 1e8

typedef struct {
    double m;   /* mass [kg] */
    double g;   /* gravitational acceleration [m/s2] */
    double Jxx; /* moment of inertia about body x [kg m2] */
    double Jyy; /* moment of inertia about body y [kg m2] */
    double Jzz; /* moment of inertia about body z [kg m2] */
    double l;   /* arm length [m] */
    double d;   /* drag coefficient [1/s]: vertical drag acceleration d vz, yaw gain */
} QcParams;

/* Table I of the paper (1 kg searcher). */
void qc_params_default(QcParams *par);

/* NULL if the parameters are usable, otherwise a static message naming the bad one. */
const char *qc_params_check(const QcParams *par);

/* Time derivative dx of the state x under input u. */
void qc_rhs(const QcParams *par, const double x[QC_NX], const double u[QC_NU],
            double dx[QC_NX]);

/* The ground rule at z = 0, applied after each substep. */
void qc_ground(const QcParams *par, double x[QC_NX], const double u[QC_NU]);

/* Number of RK4 substeps for a step of h seconds (h >= 0). */
unsigned long qc_substeps(double h);

/* Advance x by h seconds with fixed-step RK4 (ground rule after each substep), input held.
 * Returns -1 on success, or the index of the first state component that became non-finite
 * or exceeded QC_STATE_LIMIT (x then holds the offending substep's result). */
int qc_advance(const QcParams *par, double x[QC_NX], const double u[QC_NU], double h);

/* -1 if every component is finite and within QC_STATE_LIMIT, else the first bad index. */
int qc_state_bad_index(const double x[QC_NX]);

#endif
