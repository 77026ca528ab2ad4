/* Quadcopter equations of motion, RK4 integrator and ground rule (see model.h, fmus/README.md). */
#include "model.h"

#include <math.h>

void qc_params_default(QcParams *par) {
    par->m = 1.0;
    par->g = 9.81;
    par->Jxx = 0.03;
    par->Jyy = 0.03;
    par->Jzz = 0.04;
    par->l = 0.2;
    par->d = 3.13e-5;
}

const char *qc_params_check(const QcParams *par) {
    if (!(isfinite(par->m) && par->m > 0.0)) return "m must be finite and > 0";
    if (!isfinite(par->g)) return "g must be finite";
    if (!(isfinite(par->Jxx) && par->Jxx > 0.0)) return "Jxx must be finite and > 0";
    if (!(isfinite(par->Jyy) && par->Jyy > 0.0)) return "Jyy must be finite and > 0";
    if (!(isfinite(par->Jzz) && par->Jzz > 0.0)) return "Jzz must be finite and > 0";
    if (!(isfinite(par->l) && par->l >= 0.0)) return "l must be finite and >= 0";
    if (!(isfinite(par->d) && par->d >= 0.0)) return "d must be finite and >= 0";
    return 0;
}

void qc_rhs(const QcParams *par, const double x[QC_NX], const double u[QC_NU],
            double dx[QC_NX]) {
    const double sphi = sin(x[QC_PHI]), cphi = cos(x[QC_PHI]);
    const double sth = sin(x[QC_THETA]), cth = cos(x[QC_THETA]);
    const double spsi = sin(x[QC_PSI]), cpsi = cos(x[QC_PSI]);
    const double a = u[QC_U1] / par->m; /* specific thrust [m/s2] */
    const double p = x[QC_P], q = x[QC_Q], r = x[QC_R];

    dx[QC_X] = x[QC_VX];
    dx[QC_Y] = x[QC_VY];
    dx[QC_Z] = x[QC_VZ];
    dx[QC_VX] = (spsi * sphi + cpsi * sth * cphi) * a;
    dx[QC_VY] = (-cpsi * sphi + spsi * sth * cphi) * a;
    dx[QC_VZ] = -par->g + cth * cphi * a - par->d * x[QC_VZ];
    /* The paper's assumption: Euler rates equal body rates. */
    dx[QC_PHI] = p;
    dx[QC_THETA] = q;
    dx[QC_PSI] = r;
    dx[QC_P] = (par->Jyy - par->Jzz) / par->Jxx * q * r + u[QC_U2] * par->l / par->Jxx;
    dx[QC_Q] = (par->Jzz - par->Jxx) / par->Jyy * p * r + u[QC_U3] * par->l / par->Jyy;
    dx[QC_R] = (par->Jxx - par->Jyy) / par->Jzz * p * q + u[QC_U4] * par->d / par->Jzz;
}

void qc_ground(const QcParams *par, double x[QC_NX], const double u[QC_NU]) {
    if (x[QC_Z] < 0.0) {
        x[QC_Z] = 0.0;
        if (x[QC_VZ] < 0.0) x[QC_VZ] = 0.0;
    }
    if (x[QC_Z] <= 0.0) {
        const double fz = cos(x[QC_THETA]) * cos(x[QC_PHI]) * u[QC_U1] / par->m - par->g;
        if (fz <= 0.0) {
            /* Thrust cannot lift it: the vehicle rests on the ground. */
            x[QC_VX] = 0.0;
            x[QC_VY] = 0.0;
            x[QC_VZ] = 0.0;
        }
    }
}

unsigned long qc_substeps(double h) {
    const double n = ceil(h / QC_MAX_SUBSTEP);
    return n < 1.0 ? 1ul : (unsigned long)n;
}

int qc_state_bad_index(const double x[QC_NX]) {
    int i;
    for (i = 0; i < QC_NX; ++i) {
        if (!(fabs(x[i]) <= QC_STATE_LIMIT)) return i; /* also catches NaN */
    }
    return -1;
}

int qc_advance(const QcParams *par, double x[QC_NX], const double u[QC_NU], double h) {
    const unsigned long n = qc_substeps(h);
    const double hs = h / (double)n;
    double k1[QC_NX], k2[QC_NX], k3[QC_NX], k4[QC_NX], xt[QC_NX];
    unsigned long s;
    int i, bad;

    if (h <= 0.0) return -1;
    for (s = 0; s < n; ++s) {
        qc_rhs(par, x, u, k1);
        for (i = 0; i < QC_NX; ++i) xt[i] = x[i] + 0.5 * hs * k1[i];
        qc_rhs(par, xt, u, k2);
        for (i = 0; i < QC_NX; ++i) xt[i] = x[i] + 0.5 * hs * k2[i];
        qc_rhs(par, xt, u, k3);
        for (i = 0; i < QC_NX; ++i) xt[i] = x[i] + hs * k3[i];
        qc_rhs(par, xt, u, k4);
        for (i = 0; i < QC_NX; ++i) {
            x[i] += hs / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
        }
        qc_ground(par, x, u);
        bad = qc_state_bad_index(x);
        if (bad >= 0) return bad;
    }
    return -1;
}
