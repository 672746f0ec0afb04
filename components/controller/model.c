/*
 * Backstepping sliding mode controller, eq 16-48: C99 port of
 * components/controller/model.py (see model.h and docs/controller.md section 6).
 *
 * Operation order and parenthesisation follow model.py line by line so that, with
 * IEEE doubles, no FMA contraction and the same libm, the results are bit-identical
 * (tests/test_core_controller.py).
 */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

#define PI 3.141592653589793   /* Python's math.pi */

/* ------------------------------------------------------------------ parameter table
 * Declaration order of shell.py (names, units, minimum, default); tested against the
 * Python declarations by tests/test_core_controller.py. */
static const char *const REAL_NAMES[CONTROLLER_N_REAL_PARAMS] = {
    "A1_x", "A1_y", "A1_z", "B1_x", "B1_y", "B1_z", "D1_x", "D1_y", "D1_z",
    "K1_x", "K1_y", "K1_z",
    "A2_x", "A2_y", "A2_z", "B2_x", "B2_y", "B2_z", "D2_x", "D2_y", "D2_z",
    "K2_x", "K2_y", "K2_z",
    "A3_phi", "A3_theta", "A3_psi", "B3_phi", "B3_theta", "B3_psi",
    "D3_phi", "D3_theta", "D3_psi", "K3_phi", "K3_theta", "K3_psi",
    "A4_phi", "A4_theta", "A4_psi", "B4_phi", "B4_theta", "B4_psi",
    "D4_phi", "D4_theta", "D4_psi", "K4_phi", "K4_theta", "K4_psi",
    "m", "g", "Ixx", "Iyy", "Izz", "Ir", "l", "k_d", "k_p", "c_dx", "c_dy", "c_dz",
    "k_dx", "k_dy", "k_dz", "omega_max", "tau_xi_d"};
/* unit of the error of each level (B, D), A and K are 1/s */
static const char *const ERR_UNIT[4] = {"m", "m/s", "rad", "rad/s"};
static const char *const PHYS_UNIT[17] = {
    "kg", "m/s2", "kg.m2", "kg.m2", "kg.m2", "kg.m2", "m", "N.s2/rad2", "N.m.s2/rad2",
    "kg/s", "kg/s", "kg/s", "N.m.s2/rad2", "N.m.s2/rad2", "N.m.s2/rad2", "rad/s", "s"};
static const double PHYS_MIN[17] = {
    1e-6, 0.0, 1e-12, 1e-12, 1e-12, 0.0, 1e-9, 1e-15, 1e-15,
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
static const char *const LAW_NAMES[2] = {"bioinspired", "conventional"};
static const char *const XI_D_DOT_NAMES[3] = {"difference", "filtered", "dropped"};

double *controller_real_param(ControllerParams *p, int k)
{
    if (k >= 0 && k < CONTROLLER_N_GAINS) {
        int lvl = k / 12, letter = (k % 12) / 3, axis = k % 3;
        double *arr = letter == 0 ? p->A : letter == 1 ? p->B : letter == 2 ? p->D : p->K;
        return &arr[3 * lvl + axis];
    }
    switch (k - CONTROLLER_N_GAINS) {
    case 0: return &p->m;
    case 1: return &p->g;
    case 2: return &p->Ixx;
    case 3: return &p->Iyy;
    case 4: return &p->Izz;
    case 5: return &p->Ir;
    case 6: return &p->l;
    case 7: return &p->k_d;
    case 8: return &p->k_p;
    case 9: return &p->c_dx;
    case 10: return &p->c_dy;
    case 11: return &p->c_dz;
    case 12: return &p->k_dx;
    case 13: return &p->k_dy;
    case 14: return &p->k_dz;
    case 15: return &p->omega_max;
    case 16: return &p->tau_xi_d;
    default: return NULL;
    }
}

const char *controller_real_param_name(int k)
{
    return (k >= 0 && k < CONTROLLER_N_REAL_PARAMS) ? REAL_NAMES[k] : NULL;
}

const char *controller_real_param_unit(int k)
{
    if (k >= 0 && k < CONTROLLER_N_GAINS) {
        int lvl = k / 12, letter = (k % 12) / 3;
        return (letter == 0 || letter == 3) ? "1/s" : ERR_UNIT[lvl];
    }
    if (k >= CONTROLLER_N_GAINS && k < CONTROLLER_N_REAL_PARAMS)
        return PHYS_UNIT[k - CONTROLLER_N_GAINS];
    return NULL;
}

double controller_real_param_min(int k)
{
    if (k >= 0 && k < CONTROLLER_N_GAINS)
        return 0.0;
    if (k >= CONTROLLER_N_GAINS && k < CONTROLLER_N_REAL_PARAMS)
        return PHYS_MIN[k - CONTROLLER_N_GAINS];
    return 0.0;
}

/* Same checks and order as the Python FMU's setup: the vehicle model and options
 * (finite, minimum), xi_d_dot, the gains, law, then the model's own rule (filtered
 * needs tau_xi_d > 0). */
int controller_check(const ControllerParams *p, char *msg, size_t n)
{
    static const char *const who = "BacksteppingController: parameter";
    ControllerParams c = *p;   /* controller_real_param needs a non-const struct */
    int j;
    for (j = 0; j < CONTROLLER_N_REAL_PARAMS; j++) {
        /* physical parameters first (ControllerParams), then the gains */
        int k = j < CONTROLLER_N_REAL_PARAMS - CONTROLLER_N_GAINS ? CONTROLLER_N_GAINS + j
                                                                  : j - 17;
        double x = *controller_real_param(&c, k);
        double lo = controller_real_param_min(k);
        if (!isfinite(x)) {
            snprintf(msg, n, "%s '%s' must be finite, got %.17g", who, REAL_NAMES[k], x);
            return 1;
        }
        if (x < lo) {
            snprintf(msg, n, "%s '%s' = %.17g is below its minimum %.17g [%s]", who,
                     REAL_NAMES[k], x, lo, controller_real_param_unit(k));
            return 1;
        }
        if (k == CONTROLLER_N_REAL_PARAMS - 1 &&
            (p->xi_d_dot < 1 || p->xi_d_dot > 3)) {   /* after tau_xi_d, as the Python */
            snprintf(msg, n, "%s 'xi_d_dot' = %d is not one of 1 (%s), 2 (%s), 3 (%s)", who,
                     p->xi_d_dot, XI_D_DOT_NAMES[0], XI_D_DOT_NAMES[1], XI_D_DOT_NAMES[2]);
            return 1;
        }
    }
    if (p->law < 1 || p->law > 2) {
        snprintf(msg, n, "%s 'law' = %d is not one of 1 (%s), 2 (%s)", who, p->law,
                 LAW_NAMES[0], LAW_NAMES[1]);
        return 1;
    }
    if (p->xi_d_dot == CONTROLLER_XI_D_DOT_FILTERED && !(p->tau_xi_d > 0.0)) {
        snprintf(msg, n, "%s 'tau_xi_d' = %.17g must be > 0 s when xi_d_dot = 'filtered'",
                 who, p->tau_xi_d);
        return 1;
    }
    if (n > 0)
        msg[0] = '\0';
    return 0;
}

void controller_init(Controller *m, const ControllerParams *p)
{
    memset(m, 0, sizeof *m);
    m->p = *p;
}

/* ------------------------------------------------------------------ shunting model */

/* Exact solution of eq 16 over h with e held (eq 17-18 vector form):
 * lam = A + |e|, V* = G / lam, V(h) = V* + (V0 - V*) exp(-lam h). */
static double shunt_step(double V, double e, double A, double B, double D, double h)
{
    double lam, G, x, Vs;
    if (e >= 0.0) {
        lam = A + e;
        G = B * e;
    } else {
        lam = A - e;
        G = D * e;
    }
    if (lam <= 0.0)         /* A = 0 and e = 0: dV/dt = 0 */
        return V;
    x = lam * h;
    Vs = G / lam;
    if (x < 700.0)
        Vs = Vs + (V - Vs) * exp(-x);
    /* float guard (one ulp past a bound), not a limiter */
    if (Vs > B)
        return B;
    if (Vs < -D)
        return -D;
    return Vs;
}

/* Right-hand side of eq 16 (eq 17), for K dVs/dt in eq 27 and 41. */
static double shunt_rate(double V, double e, double A, double B, double D)
{
    if (e >= 0.0)
        return -(A + e) * V + B * e;
    return -(A - e) * V + D * e;
}

/* Angle to (-pi, pi]. */
static double wrap(double a)
{
    if (-PI < a && a <= PI)
        return a;
    a = fmod(a + PI, 2.0 * PI);
    if (a <= 0.0)
        a += 2.0 * PI;
    return a - PI;
}

/* (V_s, dV_s/dt) of error i: shunting state (eq 16) or sat(e; -D, B) (Sec 4). */
static void level(const Controller *m, int i, double e, double e_dot, double *V, double *dV)
{
    const ControllerParams *p = &m->p;
    if (p->law == CONTROLLER_LAW_BIOINSPIRED) {
        *V = m->V[i];
        *dV = shunt_rate(*V, e, p->A[i], p->B[i], p->D[i]);
        return;
    }
    if (e >= p->B[i]) {
        *V = p->B[i];
        *dV = 0.0;
    } else if (e <= -p->D[i]) {
        *V = -p->D[i];
        *dV = 0.0;
    } else {
        *V = e;
        *dV = e_dot;
    }
}

/* Thrust to [0, 4 k_d w_max^2]; torques scaled by one factor so eq 15 gives squared
 * rotor speeds in [0, w_max^2] (thrust priority, torque direction kept). */
static void limit(const ControllerParams *p, double *T, double *tr, double *tp, double *ty,
                  double *sat)
{
    double w2 = p->omega_max * p->omega_max;
    double Tmax = 4.0 * p->k_d * w2;
    double s0, u2, u3, u4, ds[4], lam = 1.0;
    int j;
    *sat = 0.0;
    if (*T > Tmax) {
        *T = Tmax;
        *sat = 1.0;
    } else if (*T < 0.0) {
        *T = 0.0;
        *sat = 1.0;
    }
    s0 = *T / (4.0 * p->k_d);          /* common squared speed from thrust */
    /* eq 15 inverse: squared speed deviations produced by the torques */
    u2 = *tr / (p->l * p->k_d);
    u3 = *tp / (p->l * p->k_d);
    u4 = *ty / (4.0 * p->k_p);
    ds[0] = -0.5 * u3 + u4;
    ds[1] = 0.5 * u2 - u4;
    ds[2] = 0.5 * u3 + u4;
    ds[3] = -0.5 * u2 - u4;
    for (j = 0; j < 4; j++) {
        double d = ds[j], top;
        if (d > 0.0) {
            top = (w2 - s0) / d;
            if (top < lam)
                lam = top;
        } else if (d < 0.0) {
            top = s0 / -d;
            if (top < lam)
                lam = top;
        }
    }
    if (lam < 1.0) {
        if (0.0 > lam)                 /* Python max(lam, 0.0) */
            lam = 0.0;
        *tr = lam * *tr;
        *tp = lam * *tp;
        *ty = lam * *ty;
        *sat = 1.0;
    }
}

/* ------------------------------------------------------------------ the law */

/* model.py compute(): r = inputs[0..11], s = inputs[12..23]; stores errors, xi_d. */
static void compute(Controller *m, const double *in, double *out)
{
    const ControllerParams *p = &m->p;
    const double *K = p->K;
    const double *r = in, *s = in + 12;
    const double mass = p->m;
    const double pos[3] = {s[0], s[2], s[4]};
    const double vel[3] = {s[1], s[3], s[5]};
    const double cd[3] = {p->c_dx, p->c_dy, p->c_dz};
    const double dphi = s[7], dth = s[9], dpsi = s[11];
    double U[3], acc[3], racc[3], Vout[12];
    double Ux, Uy, Uz, psi_d, cps, sps, den, theta_d, phi_d, U1;
    double dphi_d, dth_d, xi_d[3], xi_dd[3], xi_ddd[3], ang[3], rate[3];
    double a, b, f_psi, tau_yaw, s13, s24, om_bar, gyro, f_phi, f_th, tau_roll, tau_pitch;
    double sat;
    int k;

    for (k = 0; k < 3; k++) {
        double pd = r[3 * k], vd = r[3 * k + 1], ad = r[3 * k + 2];
        double ep, V1, dV1, alpha1, ev, V2, dV2, f, a_cmd;
        ep = pd - pos[k];                                   /* eq 19 */
        level(m, k, ep, vd - vel[k], &V1, &dV1);
        alpha1 = vd + K[k] * V1;                            /* eq 22 */
        ev = alpha1 - vel[k];                               /* eq 24 */
        level(m, 3 + k, ev, 0.0, &V2, &dV2);
        f = -cd[k] / mass * vel[k];                         /* eq 13 drag (-g in U_z, eq 30) */
        a_cmd = ad + K[k] * dV1 + ep + K[3 + k] * V2;       /* eq 27 without -f: eq 48 row */
        acc[k] = a_cmd;
        U[k] = a_cmd - f;                                   /* eq 27 */
        m->e[k] = ep;
        m->e[3 + k] = ev;
        Vout[k] = V1;
        Vout[3 + k] = V2;
    }
    Ux = U[0];
    Uy = U[1];
    Uz = U[2];
    psi_d = r[9];
    cps = cos(psi_d);
    sps = sin(psi_d);
    den = Uz + p->g;
    if (den < 1e-6)          /* eq 31 needs U_z + g > 0 (upward thrust); guard */
        den = 1e-6;
    theta_d = atan((Ux * cps + Uy * sps) / den);                     /* eq 31 */
    phi_d = atan(cos(theta_d) * (Ux * sps - Uy * cps) / den);        /* eq 31 */
    U1 = mass * sqrt(Ux * Ux + Uy * Uy + (Uz + p->g) * (Uz + p->g)); /* eq 32 */

    /* xi_d_dot of phi_d, theta_d (alpha2, eq 36; docs/controller.md 2.4) */
    if (p->xi_d_dot == CONTROLLER_XI_D_DOT_DIFFERENCE && m->prev_valid) {
        dphi_d = (phi_d - m->xi_prev[0]) / m->h_prev;   /* backward difference */
        dth_d = (theta_d - m->xi_prev[1]) / m->h_prev;
    } else if (p->xi_d_dot == CONTROLLER_XI_D_DOT_FILTERED && m->q_valid) {
        dphi_d = (phi_d - m->q[0]) / p->tau_xi_d;       /* dirty derivative (ours) */
        dth_d = (theta_d - m->q[1]) / p->tau_xi_d;
    } else {
        dphi_d = dth_d = 0.0;    /* first step, or dropped (not the paper's reading) */
    }
    m->xi_d[0] = phi_d;
    m->xi_d[1] = theta_d;
    xi_d[0] = phi_d;
    xi_d[1] = theta_d;
    xi_d[2] = psi_d;
    xi_dd[0] = dphi_d;
    xi_dd[1] = dth_d;
    xi_dd[2] = r[10];
    xi_ddd[0] = 0.0;         /* eq 42 / Remark 3: phi_d, theta_d second derivatives dropped */
    xi_ddd[1] = 0.0;
    xi_ddd[2] = r[11];
    ang[0] = s[6];
    ang[1] = s[8];
    ang[2] = s[10];
    rate[0] = dphi;
    rate[1] = dth;
    rate[2] = dpsi;
    /* Omega_bar (eq 13) from eq 15 with U2 = U3 = 0 (exact to first order in U2, U3) */
    a = U1 / p->k_d;
    for (k = 0; k < 3; k++) {
        int i3 = 6 + k, i4 = 9 + k;
        double ew, V3, dV3, alpha2, emu, V4, dV4;
        ew = xi_d[k] - ang[k];                              /* eq 33 */
        if (k == 2)
            ew = wrap(ew);                                  /* yaw error to (-pi, pi] */
        level(m, i3, ew, xi_dd[k] - rate[k], &V3, &dV3);
        alpha2 = xi_dd[k] + K[i3] * V3;                     /* eq 36 */
        emu = alpha2 - rate[k];                             /* eq 38 */
        level(m, i4, emu, 0.0, &V4, &dV4);
        racc[k] = xi_ddd[k] + K[i3] * dV3 + ew + K[i4] * V4;   /* eq 41-42 without -f: eq 48 row */
        m->e[i3] = ew;
        m->e[i4] = emu;
        Vout[i3] = V3;
        Vout[i4] = V4;
    }
    /* eq 47: U4 = Izz (-f_psi + ...); f_psi from eq 13 row 6 */
    f_psi = (p->Ixx - p->Iyy) / p->Izz * dphi * dth - p->k_dz / p->Izz * dpsi * dpsi;
    tau_yaw = p->Izz * (racc[2] - f_psi);                                         /* eq 47 */
    b = tau_yaw / p->k_p;
    s13 = 0.5 * (a + b);
    s24 = 0.5 * (a - b);
    om_bar = 2.0 * (sqrt((0.0 > s13 ? 0.0 : s13) * 0.5) - sqrt((0.0 > s24 ? 0.0 : s24) * 0.5));
    gyro = p->Ir * om_bar;
    f_phi = (p->Iyy - p->Izz) / p->Ixx * dth * dpsi - gyro / p->Ixx * dth
            - p->k_dx / p->Ixx * dphi * dphi;                                     /* eq 13 row 4 */
    f_th = (p->Izz - p->Ixx) / p->Iyy * dphi * dpsi - gyro / p->Iyy * dphi
           - p->k_dy / p->Iyy * dth * dth;                                        /* eq 13 row 5 */
    tau_roll = p->Ixx * (racc[0] - f_phi);     /* eq 45: l*U2 = Ixx (...) */
    tau_pitch = p->Iyy * (racc[1] - f_th);     /* eq 46: l*U3 = Iyy (...) */

    sat = 0.0;
    if (p->omega_max > 0.0)
        limit(p, &U1, &tau_roll, &tau_pitch, &tau_yaw, &sat);
    out[0] = U1;
    out[1] = tau_roll;
    out[2] = tau_pitch;
    out[3] = tau_yaw;
    out[4] = acc[0];
    out[5] = acc[1];
    out[6] = acc[2];
    out[7] = racc[0];
    out[8] = racc[1];
    out[9] = racc[2];
    out[10] = phi_d;
    out[11] = theta_d;
    out[12] = sat;
    for (k = 0; k < 12; k++)
        out[13 + k] = Vout[k];
}

void controller_outputs(Controller *m, const double *inputs, double *outputs)
{
    compute(m, inputs, m->out);
    if (outputs != NULL && outputs != m->out)
        memcpy(outputs, m->out, sizeof m->out);
}

void controller_step(Controller *m, double t, double h, const double *inputs)
{
    const ControllerParams *p = &m->p;
    int i;
    (void)t;
    if (inputs != NULL) {
        double scratch[CONTROLLER_N_OUT];
        compute(m, inputs, scratch);     /* same errors as controller_outputs */
    }
    if (p->law == CONTROLLER_LAW_BIOINSPIRED)
        for (i = 0; i < 12; i++)          /* eq 16, exact, errors held */
            m->V[i] = shunt_step(m->V[i], m->e[i], p->A[i], p->B[i], p->D[i], h);
    if (p->xi_d_dot == CONTROLLER_XI_D_DOT_DIFFERENCE) {
        if (h > 0.0) {     /* a zero-length step keeps the previous difference */
            m->xi_prev[0] = m->xi_d[0];
            m->xi_prev[1] = m->xi_d[1];
            m->h_prev = h;
            m->prev_valid = 1;
        }
    } else if (p->xi_d_dot == CONTROLLER_XI_D_DOT_FILTERED) {
        double pd = m->xi_d[0], td = m->xi_d[1];
        if (!m->q_valid) {
            m->q[0] = pd;
            m->q[1] = td;
            m->q_valid = 1;
        } else {
            double c = 1.0 - exp(-h / p->tau_xi_d);
            double q0 = m->q[0], q1 = m->q[1];
            m->q[0] = q0 + (pd - q0) * c;
            m->q[1] = q1 + (td - q1) * c;
        }
    }
}
