/*
 * QuadrotorC: the Quadrotor plant interface implemented in plain C against the
 * FMI 2.0 co-simulation headers (no Python inside).
 *
 * This file is the template a vehicle vendor follows to swap in their own plant
 * (docs/vendor_plant.md). It offers exactly the variables of the Python plant
 * (components/plant/quadrotor_fmu.py): same names, causalities, types, units and
 * parameter defaults; its value references are its own (modelDescription.xml),
 * because the master maps variables by name.
 *
 * The arithmetic replicates components/plant/model.py operation by operation
 * (same RK4 form, same evaluation order in the derivatives, same eq 15 clamp and
 * delivered-control recomputation, same process-noise addition) so that, with
 * IEEE double arithmetic, no -ffast-math and no FMA contraction, the results are
 * bit-identical to the Python plant's on the same machine (same libm).
 *
 * State order (the paper's P, eq 51):
 *   x, vx, y, vy, z, vz, phi, phi_dot, theta, theta_dot, psi, psi_dot
 * Models: "paper" (eq 13, Euler-angle rates as states) and "rigid_body"
 * (Newton-Euler eq 5-6 with body rates p, q, r as internal states).
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"

#define MODEL_GUID "{da661fcc-c5cf-585f-ac7e-9ecd17af01b7}"
#define MODEL_NAME "QuadrotorC"

/* ------------------------------------------------------------------ value references
 * Must agree with modelDescription.xml. */
#define VR_STATE0 0u      /* 0..11: the 12 states (outputs) */
#define VR_ROTOR0 12u     /* 12..15: rotor_speed_1..4 (outputs) */
#define VR_CTL0 100u      /* 100..103: thrust, tau_roll, tau_pitch, tau_yaw */
#define VR_DIST0 104u     /* 104..109: d_x, d_y, d_z, d_phi, d_theta, d_psi */
#define VR_NOISE0 110u    /* 110..121: w_<state> */
#define VR_PAR0 200u      /* 200..215: physical parameters, order of P_* below */
#define VR_X00 300u       /* 300..311: <state>_0 */
#define VR_SUBSTEPS 400u  /* Integer */
#define VR_MODEL 500u     /* String */

#define N_STATE 12
#define N_IN 22
enum { P_M, P_G, P_IXX, P_IYY, P_IZZ, P_IR, P_L, P_KD, P_KP, P_CDX, P_CDY, P_CDZ,
       P_KDX, P_KDY, P_KDZ, P_OMEGA_MAX, N_PAR };

static const char *const STATE_NAMES[N_STATE] = {
    "x", "vx", "y", "vy", "z", "vz", "phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot"};
static const char *const PAR_NAMES[N_PAR] = {
    "m", "g", "Ixx", "Iyy", "Izz", "Ir", "l", "k_d", "k_p", "c_dx", "c_dy", "c_dz",
    "k_dx", "k_dy", "k_dz", "omega_max"};
/* defaults: Table 1 of the paper, as QuadrotorParams in components/plant/model.py */
static const double PAR_DEFAULT[N_PAR] = {
    0.486, 9.81, 4.856e-3, 4.856e-3, 8.801e-3, 2.83e-5, 0.25, 2.98e-5, 3.23e-7,
    5.56e-4, 5.56e-4, 6.35e-4, 0.0, 0.0, 0.0, 0.0};
/* lower bounds (all inclusive), as the Python FMU's declarations; no upper bounds */
static const double PAR_MIN[N_PAR] = {
    1e-6, 0.0, 1e-12, 1e-12, 1e-12, 0.0, 1e-9, 1e-15, 1e-15,
    0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
#define SUBSTEPS_DEFAULT 1
#define SUBSTEPS_MIN 1
#define SUBSTEPS_MAX 100000

#define MODEL_PAPER 0
#define MODEL_RIGID 1
static const char *const MODEL_NAMES[2] = {"paper", "rigid_body"};
#define MODEL_STR_MAX 64

typedef enum { M_INSTANTIATED, M_INIT, M_STEP, M_TERMINATED, M_ERROR } Mode;

/* Everything that makes up the FMU state (copied by fmi2GetFMUstate and
 * serialised byte for byte): no pointers in here. */
typedef struct {
    Mode mode;
    double time;
    double par[N_PAR];
    double x0[N_STATE];
    int substeps;
    char model_str[MODEL_STR_MAX]; /* as set; checked when initialisation ends */
    double in[N_IN];               /* thrust, tau_*, d_*, w_* */
    int ready;                     /* model built from the current parameters */
    int model;                     /* MODEL_PAPER or MODEL_RIGID, valid if ready */
    double s[N_STATE];             /* internal state (rigid_body: p, q, r at 7, 9, 11) */
    double rotor[4];
    int limited;
    int warned_clamp;
} State;

typedef struct {
    State st;
    char *name;
    fmi2CallbackLogger logger;
    fmi2ComponentEnvironment env;
    fmi2Boolean logging_on;
    int log_warning, log_error, log_calls;
} Instance;

#define STATE_MAGIC 0x51434653u /* "QCFS" */
#define STATE_VERSION 1u
typedef struct {
    unsigned magic, version, size, pad;
    State st;
} Serialised;

/* ------------------------------------------------------------------ logging */
static void logf_(Instance *c, fmi2Status status, const char *category, const char *fmt, ...) {
    char buf[1024], esc[2048];
    size_t i, j;
    va_list ap;
    if (!c || !c->logger) return;
    if (status == fmi2Error || status == fmi2Fatal) {
        /* errors are always reported */
    } else if (!c->logging_on) {
        return;
    } else if (status == fmi2Warning && !c->log_warning) {
        return;
    } else if (status == fmi2OK && !c->log_calls) {
        return;
    }
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    /* the logger treats the message as a printf format: double every '%' and pass no
     * arguments, so loggers that do not format (e.g. plain Python callbacks) see the text */
    for (i = 0, j = 0; buf[i] && j < sizeof esc - 2; i++) {
        if (buf[i] == '%') esc[j++] = '%';
        esc[j++] = buf[i];
    }
    esc[j] = '\0';
    c->logger(c->env, c->name, status, category, esc);
}

#define ERR(c, ...) (logf_((c), fmi2Error, "logStatusError", __VA_ARGS__), fmi2Error)

static fmi2Status bad_mode(Instance *c, const char *fn) {
    static const char *const names[] = {"instantiated", "initialization", "step", "terminated", "error"};
    return ERR(c, "%s: %s not allowed in %s mode", MODEL_NAME, fn, names[c->st.mode]);
}

/* ------------------------------------------------------------------ the model
 * Each function mirrors the function of the same name in components/plant/model.py.
 * Expressions are written in the same order as there; C and Python both evaluate
 * a * b / c + d left to right, so every rounding step is the same. */

/* eq 15 solved for the squared rotor speeds, clamped; returns "limited" */
static int rotor_speeds(const double *p, double thrust, double tau_roll, double tau_pitch,
                        double tau_yaw, double w[4]) {
    double U2 = tau_roll / p[P_L];
    double U3 = tau_pitch / p[P_L];
    double a = thrust / p[P_KD];   /* s1 + s2 + s3 + s4 */
    double b = tau_yaw / p[P_KP];  /* s1 - s2 + s3 - s4 */
    double s13 = 0.5 * (a + b);
    double s24 = 0.5 * (a - b);
    double s[4];
    double wmax2 = p[P_OMEGA_MAX] * p[P_OMEGA_MAX];
    int limited = 0, i;
    s[0] = 0.5 * (s13 - U3 / p[P_KD]); /* eq 15 row 3: U3 = k_d (s3 - s1) */
    s[1] = 0.5 * (s24 + U2 / p[P_KD]); /* eq 15 row 2: U2 = k_d (s2 - s4) */
    s[2] = 0.5 * (s13 + U3 / p[P_KD]);
    s[3] = 0.5 * (s24 - U2 / p[P_KD]);
    for (i = 0; i < 4; i++) {
        double si = s[i];
        if (si < 0.0) {
            si = 0.0;
            limited = 1;
        } else if (wmax2 > 0.0 && si > wmax2) {
            si = wmax2;
            limited = 1;
        }
        w[i] = sqrt(si);
    }
    return limited;
}

/* eq 15 forward: thrust and body torques produced by rotor speeds */
static void delivered_controls(const double *p, const double w[4], double u[4]) {
    double s1 = w[0] * w[0], s2 = w[1] * w[1], s3 = w[2] * w[2], s4 = w[3] * w[3];
    u[0] = p[P_KD] * (s1 + s2 + s3 + s4);
    u[1] = p[P_L] * p[P_KD] * (s2 - s4);
    u[2] = p[P_L] * p[P_KD] * (s3 - s1);
    u[3] = p[P_KP] * (s1 - s2 + s3 - s4);
}

/* eq 13 with torques t_r = l*U2, t_p = l*U3, t_y = U4 and disturbances d */
static void deriv_paper(const double *p, const double *s, const double *u, double om_bar,
                        const double *d, double *out) {
    double vx = s[1], vy = s[3], vz = s[5];
    double phi = s[6], dphi = s[7], th = s[8], dth = s[9], psi = s[10], dpsi = s[11];
    double U1 = u[0], t_r = u[1], t_p = u[2], t_y = u[3];
    double cph = cos(phi), sph = sin(phi);
    double cth = cos(th), sth = sin(th);
    double cps = cos(psi), sps = sin(psi);
    double m = p[P_M];
    double Ixx = p[P_IXX], Iyy = p[P_IYY], Izz = p[P_IZZ];
    double gyro, ax, ay, az, aphi, ath, apsi;
    ax = -p[P_CDX] / m * vx + (cph * cps * sth + sph * sps) * U1 / m + d[0]; /* eq 13 row 1 */
    ay = -p[P_CDY] / m * vy + (cph * sps * sth - sph * cps) * U1 / m + d[1]; /* eq 13 row 2 */
    az = -p[P_CDZ] / m * vz - p[P_G] + (cph * cth) * U1 / m + d[2];          /* eq 13 row 3 */
    gyro = p[P_IR] * om_bar;
    aphi = ((Iyy - Izz) / Ixx * dth * dpsi - gyro / Ixx * dth
            - p[P_KDX] / Ixx * dphi * dphi + t_r / Ixx + d[3]);              /* eq 13 row 4 */
    ath = ((Izz - Ixx) / Iyy * dphi * dpsi - gyro / Iyy * dphi
           - p[P_KDY] / Iyy * dth * dth + t_p / Iyy + d[4]);                 /* eq 13 row 5 */
    apsi = ((Ixx - Iyy) / Izz * dphi * dth
            - p[P_KDZ] / Izz * dpsi * dpsi + t_y / Izz + d[5]);              /* eq 13 row 6 */
    out[0] = vx; out[1] = ax; out[2] = vy; out[3] = ay; out[4] = vz; out[5] = az;
    out[6] = dphi; out[7] = aphi; out[8] = dth; out[9] = ath; out[10] = dpsi; out[11] = apsi;
}

/* eq 3-4: body rates -> Euler-angle rates */
static void euler_rates(double phi, double th, double pr, double qr, double rr,
                        double *dphi, double *dth, double *dpsi) {
    double cph = cos(phi), sph = sin(phi);
    double cth = cos(th), tth = tan(th);
    *dphi = pr + (sph * qr + cph * rr) * tth;
    *dth = cph * qr - sph * rr;
    *dpsi = (sph * qr + cph * rr) / cth;
}

/* eq 4 (row 1 with S_theta): omega = W(xi) xi_dot */
static void body_rates(double phi, double th, double dphi, double dth, double dpsi,
                       double *pr, double *qr, double *rr) {
    double cph = cos(phi), sph = sin(phi);
    double cth = cos(th), sth = sin(th);
    *pr = dphi - sth * dpsi;
    *qr = cph * dth + sph * cth * dpsi;
    *rr = -sph * dth + cph * cth * dpsi;
}

/* eq 5-6 (Newton-Euler) on the state (pos, vel, phi, p, theta, q, psi, r) */
static void deriv_rigid(const double *p, const double *s, const double *u, double om_bar,
                        const double *d, double *out) {
    double vx = s[1], vy = s[3], vz = s[5];
    double phi = s[6], pr = s[7], th = s[8], qr = s[9], psi = s[10], rr = s[11];
    double U1 = u[0], t_r = u[1], t_p = u[2], t_y = u[3];
    double cph = cos(phi), sph = sin(phi);
    double cth = cos(th), sth = sin(th);
    double cps = cos(psi), sps = sin(psi);
    double m = p[P_M];
    double Ixx = p[P_IXX], Iyy = p[P_IYY], Izz = p[P_IZZ];
    double gyro, ax, ay, az, dp, dq, dr, dphi, dth, dpsi;
    /* eq 5: m a = J_r [0 0 U1] + [0 0 -m g] + F_D (eq 8); J_r third column (eq 1) */
    ax = ((cph * cps * sth + sph * sps) * U1 - p[P_CDX] * vx) / m + d[0];
    ay = ((cph * sps * sth - sph * cps) * U1 - p[P_CDY] * vy) / m + d[1];
    az = ((cph * cth) * U1 - p[P_CDZ] * vz) / m - p[P_G] + d[2];
    gyro = p[P_IR] * om_bar;
    /* eq 6: I w_dot = -w x I w + G_f + tau_M + tau_c, tau_M = -Ir Om_bar (w x e3) (eq 11) */
    dp = ((Iyy - Izz) * qr * rr - gyro * qr - p[P_KDX] * pr * pr + t_r) / Ixx + d[3];
    dq = ((Izz - Ixx) * pr * rr + gyro * pr - p[P_KDY] * qr * qr + t_p) / Iyy + d[4];
    dr = ((Ixx - Iyy) * pr * qr - p[P_KDZ] * rr * rr + t_y) / Izz + d[5];
    euler_rates(phi, th, pr, qr, rr, &dphi, &dth, &dpsi);
    out[0] = vx; out[1] = ax; out[2] = vy; out[3] = ay; out[4] = vz; out[5] = az;
    out[6] = dphi; out[7] = dp; out[8] = dth; out[9] = dq; out[10] = dpsi; out[11] = dr;
}

/* interface state (Euler-angle rates) -> internal state */
static void to_internal(int model, const double *x, double *s) {
    int i;
    for (i = 0; i < N_STATE; i++) s[i] = x[i];
    if (model == MODEL_RIGID)
        body_rates(x[6], x[8], x[7], x[9], x[11], &s[7], &s[9], &s[11]);
}

/* internal state -> the 12 interface states */
static void interface_state(int model, const double *s, double *x) {
    int i;
    for (i = 0; i < N_STATE; i++) x[i] = s[i];
    if (model == MODEL_RIGID)
        euler_rates(s[6], s[8], s[7], s[9], s[11], &x[7], &x[9], &x[11]);
}

/* QuadrotorModel.step: advance by h with controls and disturbances held */
static void model_step(State *st, double h) {
    const double *p = st->par;
    const double *d = st->in + 4;
    const double *w = st->in + 10;
    void (*f)(const double *, const double *, const double *, double, const double *, double *) =
        st->model == MODEL_PAPER ? deriv_paper : deriv_rigid;
    double u[4], om_bar, dt, k1[N_STATE], k2[N_STATE], k3[N_STATE], k4[N_STATE];
    double s[N_STATE], s2[N_STATE], s3[N_STATE], s4[N_STATE];
    int n = st->substeps, it, i, any_w = 0;

    u[0] = st->in[0]; u[1] = st->in[1]; u[2] = st->in[2]; u[3] = st->in[3];
    st->limited = rotor_speeds(p, u[0], u[1], u[2], u[3], st->rotor);
    if (st->limited) delivered_controls(p, st->rotor, u);
    om_bar = st->rotor[0] - st->rotor[1] + st->rotor[2] - st->rotor[3]; /* eq 13: Omega_bar */
    dt = h / (double)n;
    memcpy(s, st->s, sizeof s);
    for (it = 0; it < n; it++) { /* classic RK4 */
        f(p, s, u, om_bar, d, k1);
        for (i = 0; i < N_STATE; i++) s2[i] = s[i] + 0.5 * dt * k1[i];
        f(p, s2, u, om_bar, d, k2);
        for (i = 0; i < N_STATE; i++) s3[i] = s[i] + 0.5 * dt * k2[i];
        f(p, s3, u, om_bar, d, k3);
        for (i = 0; i < N_STATE; i++) s4[i] = s[i] + dt * k3[i];
        f(p, s4, u, om_bar, d, k4);
        for (i = 0; i < N_STATE; i++)
            s[i] = s[i] + dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    memcpy(st->s, s, sizeof s);
    for (i = 0; i < N_STATE; i++)
        if (w[i] != 0.0) any_w = 1; /* Python any(w): NaN counts, -0.0 does not */
    if (any_w) {
        /* process noise: added once per communication step, on interface states */
        double x[N_STATE];
        interface_state(st->model, st->s, x);
        for (i = 0; i < N_STATE; i++) x[i] = x[i] + w[i];
        to_internal(st->model, x, st->s);
    }
}

/* ------------------------------------------------------------------ setup */
static fmi2Status check_parameters(Instance *c, int *model) {
    State *st = &c->st;
    int i;
    for (i = 0; i < N_PAR; i++) {
        double x = st->par[i];
        if (!isfinite(x))
            return ERR(c, "%s (%s): parameter '%s' must be finite, got %g", MODEL_NAME, c->name,
                       PAR_NAMES[i], x);
        if (x < PAR_MIN[i])
            return ERR(c, "%s (%s): parameter '%s' = %.17g is below its minimum %.17g",
                       MODEL_NAME, c->name, PAR_NAMES[i], x, PAR_MIN[i]);
    }
    for (i = 0; i < N_STATE; i++)
        if (!isfinite(st->x0[i]))
            return ERR(c, "%s (%s): parameter '%s_0' must be finite, got %g", MODEL_NAME, c->name,
                       STATE_NAMES[i], st->x0[i]);
    if (st->substeps < SUBSTEPS_MIN || st->substeps > SUBSTEPS_MAX)
        return ERR(c, "%s (%s): parameter 'substeps' = %d is outside [%d, %d]", MODEL_NAME,
                   c->name, st->substeps, SUBSTEPS_MIN, SUBSTEPS_MAX);
    for (i = 0; i < 2; i++)
        if (strcmp(st->model_str, MODEL_NAMES[i]) == 0) {
            *model = i;
            return fmi2OK;
        }
    return ERR(c, "%s (%s): parameter 'model' = '%s' is not one of paper, rigid_body", MODEL_NAME,
               c->name, st->model_str);
}

/* build the model from the parameters (Python: ProjectSlave.setup) */
static fmi2Status ensure_setup(Instance *c) {
    State *st = &c->st;
    int model = MODEL_PAPER;
    if (st->ready) return fmi2OK;
    if (check_parameters(c, &model) != fmi2OK) return fmi2Error;
    st->model = model;
    to_internal(model, st->x0, st->s);
    st->rotor[0] = st->rotor[1] = st->rotor[2] = st->rotor[3] = 0.0;
    st->limited = 0;
    st->ready = 1;
    return fmi2OK;
}

static void set_defaults(State *st) {
    memset(st, 0, sizeof *st);
    st->mode = M_INSTANTIATED;
    memcpy(st->par, PAR_DEFAULT, sizeof st->par);
    st->substeps = SUBSTEPS_DEFAULT;
    strcpy(st->model_str, "paper");
}

static int params_settable(const State *st) {
    return st->mode == M_INSTANTIATED || st->mode == M_INIT;
}

/* ------------------------------------------------------------------ FMI: common */
const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    if (!c) return fmi2Error;
    c->logging_on = loggingOn;
    if (nCategories == 0) {
        c->log_warning = c->log_error = c->log_calls = loggingOn ? 1 : 0;
        return fmi2OK;
    }
    if (!categories) return ERR(c, "%s: fmi2SetDebugLogging: categories is NULL", MODEL_NAME);
    c->log_warning = c->log_error = c->log_calls = 0;
    for (i = 0; i < nCategories; i++) {
        const char *k = categories[i];
        if (!k) return ERR(c, "%s: fmi2SetDebugLogging: category %u is NULL", MODEL_NAME, (unsigned)i);
        if (strcmp(k, "logAll") == 0) c->log_warning = c->log_error = c->log_calls = 1;
        else if (strcmp(k, "logStatusWarning") == 0) c->log_warning = 1;
        else if (strcmp(k, "logStatusError") == 0) c->log_error = 1;
        else if (strcmp(k, "logCalls") == 0) c->log_calls = 1;
        else return ERR(c, "%s: fmi2SetDebugLogging: unknown log category '%s'", MODEL_NAME, k);
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance tmp, *c;
    (void)fmuResourceLocation;
    (void)visible;
    memset(&tmp, 0, sizeof tmp);
    tmp.name = (char *)(instanceName ? instanceName : "?");
    tmp.logger = functions ? functions->logger : NULL;
    tmp.env = functions ? functions->componentEnvironment : NULL;
    if (!instanceName || !*instanceName) {
        logf_(&tmp, fmi2Error, "logStatusError", "%s: fmi2Instantiate: missing instance name", MODEL_NAME);
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        logf_(&tmp, fmi2Error, "logStatusError", "%s: fmi2Instantiate: only co-simulation is supported", MODEL_NAME);
        return NULL;
    }
    if (!fmuGUID || strcmp(fmuGUID, MODEL_GUID) != 0) {
        logf_(&tmp, fmi2Error, "logStatusError", "%s: fmi2Instantiate: GUID %s does not match %s", MODEL_NAME,
            fmuGUID ? fmuGUID : "(null)", MODEL_GUID);
        return NULL;
    }
    c = (Instance *)calloc(1, sizeof *c);
    if (!c) {
        logf_(&tmp, fmi2Error, "logStatusError", "%s: fmi2Instantiate: out of memory", MODEL_NAME);
        return NULL;
    }
    c->name = (char *)malloc(strlen(instanceName) + 1);
    if (!c->name) {
        free(c);
        logf_(&tmp, fmi2Error, "logStatusError", "%s: fmi2Instantiate: out of memory", MODEL_NAME);
        return NULL;
    }
    strcpy(c->name, instanceName);
    c->logger = tmp.logger;
    c->env = tmp.env;
    c->logging_on = loggingOn;
    c->log_warning = c->log_error = c->log_calls = loggingOn ? 1 : 0;
    set_defaults(&c->st);
    logf_(c, fmi2OK, "logCalls", "fmi2Instantiate: %s", instanceName);
    return c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return;
    free(c->name);
    free(c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime, fmi2Boolean stopTimeDefined,
                               fmi2Real stopTime) {
    Instance *c = (Instance *)comp;
    (void)toleranceDefined;
    (void)tolerance;
    if (!c) return fmi2Error;
    if (c->st.mode != M_INSTANTIATED) return bad_mode(c, "fmi2SetupExperiment");
    if (!isfinite(startTime))
        return ERR(c, "%s: fmi2SetupExperiment: start time must be finite", MODEL_NAME);
    if (stopTimeDefined && stopTime < startTime)
        return ERR(c, "%s: fmi2SetupExperiment: stop time %g before start time %g", MODEL_NAME,
                   stopTime, startTime);
    c->st.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (c->st.mode != M_INSTANTIATED) return bad_mode(c, "fmi2EnterInitializationMode");
    c->st.mode = M_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (c->st.mode != M_INIT) return bad_mode(c, "fmi2ExitInitializationMode");
    if (ensure_setup(c) != fmi2OK) return fmi2Error; /* stays in initialization mode */
    c->st.mode = M_STEP;
    logf_(c, fmi2OK, "logCalls", "fmi2ExitInitializationMode: model %s, %d substeps",
          MODEL_NAMES[c->st.model], c->st.substeps);
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (c->st.mode != M_STEP && c->st.mode != M_INIT) return bad_mode(c, "fmi2Terminate");
    c->st.mode = M_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    set_defaults(&c->st); /* back to the state right after fmi2Instantiate */
    logf_(c, fmi2OK, "logCalls", "fmi2Reset");
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMI: get/set */
static int is_output_vr(fmi2ValueReference r) { return r < VR_ROTOR0 + 4u; }

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    State *st;
    double x[N_STATE];
    int have_x = 0;
    size_t k;
    if (!c) return fmi2Error;
    st = &c->st;
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return ERR(c, "%s: fmi2GetReal: NULL argument", MODEL_NAME);
    if (st->mode == M_ERROR) return bad_mode(c, "fmi2GetReal");
    for (k = 0; k < nvr; k++) {
        fmi2ValueReference r = vr[k];
        if (is_output_vr(r)) {
            if (!st->ready) {
                /* outputs before initialisation ends: from the current parameters */
                if (st->mode == M_INSTANTIATED)
                    return ERR(c, "%s: fmi2GetReal: output vr %u not available before "
                               "fmi2EnterInitializationMode", MODEL_NAME, r);
                if (ensure_setup(c) != fmi2OK) return fmi2Error;
            }
            if (!have_x) {
                interface_state(st->model, st->s, x);
                have_x = 1;
            }
            value[k] = r < VR_ROTOR0 ? x[r - VR_STATE0] : st->rotor[r - VR_ROTOR0];
        } else if (r >= VR_CTL0 && r < VR_CTL0 + N_IN) {
            value[k] = st->in[r - VR_CTL0];
        } else if (r >= VR_PAR0 && r < VR_PAR0 + N_PAR) {
            value[k] = st->par[r - VR_PAR0];
        } else if (r >= VR_X00 && r < VR_X00 + N_STATE) {
            value[k] = st->x0[r - VR_X00];
        } else {
            return ERR(c, "%s: fmi2GetReal: unknown Real value reference %u", MODEL_NAME, r);
        }
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    State *st;
    size_t k;
    if (!c) return fmi2Error;
    st = &c->st;
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return ERR(c, "%s: fmi2SetReal: NULL argument", MODEL_NAME);
    if (st->mode == M_TERMINATED || st->mode == M_ERROR) return bad_mode(c, "fmi2SetReal");
    /* check every reference first, so a bad call changes nothing */
    for (k = 0; k < nvr; k++) {
        fmi2ValueReference r = vr[k];
        if (r >= VR_CTL0 && r < VR_CTL0 + N_IN) continue;
        if ((r >= VR_PAR0 && r < VR_PAR0 + N_PAR) || (r >= VR_X00 && r < VR_X00 + N_STATE)) {
            if (params_settable(st)) continue;
            return ERR(c, "%s (%s): parameter vr %u cannot be set after initialisation",
                       MODEL_NAME, c->name, r);
        }
        if (is_output_vr(r))
            return ERR(c, "%s (%s): output vr %u cannot be set", MODEL_NAME, c->name, r);
        return ERR(c, "%s: fmi2SetReal: unknown Real value reference %u", MODEL_NAME, r);
    }
    for (k = 0; k < nvr; k++) {
        fmi2ValueReference r = vr[k];
        if (r >= VR_CTL0 && r < VR_CTL0 + N_IN) {
            st->in[r - VR_CTL0] = value[k];
        } else if (r >= VR_PAR0 && r < VR_PAR0 + N_PAR) {
            st->par[r - VR_PAR0] = value[k];
            st->ready = 0;
        } else {
            st->x0[r - VR_X00] = value[k];
            st->ready = 0;
        }
    }
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    Instance *c = (Instance *)comp;
    size_t k;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return ERR(c, "%s: fmi2GetInteger: NULL argument", MODEL_NAME);
    for (k = 0; k < nvr; k++) {
        if (vr[k] != VR_SUBSTEPS)
            return ERR(c, "%s: fmi2GetInteger: unknown Integer value reference %u", MODEL_NAME, vr[k]);
        value[k] = c->st.substeps;
    }
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    Instance *c = (Instance *)comp;
    size_t k;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return ERR(c, "%s: fmi2SetInteger: NULL argument", MODEL_NAME);
    for (k = 0; k < nvr; k++)
        if (vr[k] != VR_SUBSTEPS)
            return ERR(c, "%s: fmi2SetInteger: unknown Integer value reference %u", MODEL_NAME, vr[k]);
    if (!params_settable(&c->st))
        return ERR(c, "%s (%s): parameter 'substeps' cannot be set after initialisation",
                   MODEL_NAME, c->name);
    for (k = 0; k < nvr; k++) c->st.substeps = value[k];
    c->st.ready = 0;
    return fmi2OK;
}

fmi2Status fmi2GetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    Instance *c = (Instance *)comp;
    (void)value;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return ERR(c, "%s: fmi2GetBoolean: unknown Boolean value reference %u (this FMU has none)",
               MODEL_NAME, vr ? vr[0] : 0u);
}

fmi2Status fmi2SetBoolean(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    Instance *c = (Instance *)comp;
    (void)value;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return ERR(c, "%s: fmi2SetBoolean: unknown Boolean value reference %u (this FMU has none)",
               MODEL_NAME, vr ? vr[0] : 0u);
}

fmi2Status fmi2GetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    Instance *c = (Instance *)comp;
    size_t k;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return ERR(c, "%s: fmi2GetString: NULL argument", MODEL_NAME);
    for (k = 0; k < nvr; k++) {
        if (vr[k] != VR_MODEL)
            return ERR(c, "%s: fmi2GetString: unknown String value reference %u", MODEL_NAME, vr[k]);
        value[k] = c->st.model_str; /* valid until the next call that changes it */
    }
    return fmi2OK;
}

fmi2Status fmi2SetString(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    Instance *c = (Instance *)comp;
    size_t k;
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    if (!vr || !value) return ERR(c, "%s: fmi2SetString: NULL argument", MODEL_NAME);
    for (k = 0; k < nvr; k++) {
        if (vr[k] != VR_MODEL)
            return ERR(c, "%s: fmi2SetString: unknown String value reference %u", MODEL_NAME, vr[k]);
        if (!value[k]) return ERR(c, "%s: fmi2SetString: NULL string", MODEL_NAME);
        if (strlen(value[k]) >= MODEL_STR_MAX)
            return ERR(c, "%s (%s): parameter 'model' = '%.20s...' is not one of paper, rigid_body",
                       MODEL_NAME, c->name, value[k]);
    }
    if (!params_settable(&c->st))
        return ERR(c, "%s (%s): parameter 'model' cannot be set after initialisation", MODEL_NAME,
                   c->name);
    for (k = 0; k < nvr; k++) strcpy(c->st.model_str, value[k]);
    c->st.ready = 0;
    return fmi2OK;
}

/* ------------------------------------------------------------------ FMI: FMU state */
fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = (Instance *)comp;
    State *s;
    if (!c) return fmi2Error;
    if (!FMUstate) return ERR(c, "%s: fmi2GetFMUstate: NULL argument", MODEL_NAME);
    s = (State *)*FMUstate;
    if (!s) {
        s = (State *)malloc(sizeof *s);
        if (!s) return ERR(c, "%s: fmi2GetFMUstate: out of memory", MODEL_NAME);
    }
    memcpy(s, &c->st, sizeof *s);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (!FMUstate) return ERR(c, "%s: fmi2SetFMUstate: NULL state", MODEL_NAME);
    memcpy(&c->st, FMUstate, sizeof c->st);
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (!FMUstate) return fmi2OK;
    free(*FMUstate);
    *FMUstate = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (!FMUstate || !size) return ERR(c, "%s: fmi2SerializedFMUstateSize: NULL argument", MODEL_NAME);
    *size = sizeof(Serialised);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    Instance *c = (Instance *)comp;
    Serialised out;
    if (!c) return fmi2Error;
    if (!FMUstate || !serializedState)
        return ERR(c, "%s: fmi2SerializeFMUstate: NULL argument", MODEL_NAME);
    if (size < sizeof out)
        return ERR(c, "%s: fmi2SerializeFMUstate: buffer of %u bytes, need %u", MODEL_NAME,
                   (unsigned)size, (unsigned)sizeof out);
    memset(&out, 0, sizeof out);
    out.magic = STATE_MAGIC;
    out.version = STATE_VERSION;
    out.size = (unsigned)sizeof(State);
    memcpy(&out.st, FMUstate, sizeof out.st);
    memcpy(serializedState, &out, sizeof out);
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    Instance *c = (Instance *)comp;
    Serialised in;
    State *s;
    if (!c) return fmi2Error;
    if (!serializedState || !FMUstate)
        return ERR(c, "%s: fmi2DeSerializeFMUstate: NULL argument", MODEL_NAME);
    if (size != sizeof in)
        return ERR(c, "%s: fmi2DeSerializeFMUstate: %u bytes, expected %u", MODEL_NAME,
                   (unsigned)size, (unsigned)sizeof in);
    memcpy(&in, serializedState, sizeof in);
    if (in.magic != STATE_MAGIC || in.version != STATE_VERSION || in.size != sizeof(State) ||
        in.st.mode < M_INSTANTIATED || in.st.mode > M_ERROR ||
        (in.st.ready && (in.st.model < MODEL_PAPER || in.st.model > MODEL_RIGID ||
                         in.st.substeps < SUBSTEPS_MIN || in.st.substeps > SUBSTEPS_MAX)))
        return ERR(c, "%s: fmi2DeSerializeFMUstate: not a %s state of this build", MODEL_NAME,
                   MODEL_NAME);
    s = (State *)*FMUstate;
    if (!s) {
        s = (State *)malloc(sizeof *s);
        if (!s) return ERR(c, "%s: fmi2DeSerializeFMUstate: out of memory", MODEL_NAME);
    }
    memcpy(s, &in.st, sizeof *s);
    s->model_str[MODEL_STR_MAX - 1] = '\0';
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component comp, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown_ref; (void)nUnknown; (void)vKnown_ref; (void)nKnown; (void)dvKnown;
    (void)dvUnknown;
    return ERR((Instance *)comp, "%s: directional derivatives are not provided", MODEL_NAME);
}

/* ------------------------------------------------------------------ FMI: co-simulation */
fmi2Status fmi2SetRealInputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    if (!comp) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return ERR((Instance *)comp, "%s: input derivatives are not supported (canInterpolateInputs=false)",
               MODEL_NAME);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component comp, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[], fmi2Real value[]) {
    (void)vr; (void)order; (void)value;
    if (!comp) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    return ERR((Instance *)comp, "%s: output derivatives are not provided (maxOutputDerivativeOrder=0)",
               MODEL_NAME);
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = (Instance *)comp;
    State *st;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi2Error;
    st = &c->st;
    if (st->mode == M_INSTANTIATED || st->mode == M_INIT) {
        /* like the Python shell: tolerate masters that skip exitInitializationMode */
        if (ensure_setup(c) != fmi2OK) return fmi2Error;
        st->mode = M_STEP;
    }
    if (st->mode != M_STEP) return bad_mode(c, "fmi2DoStep");
    if (!(communicationStepSize > 0.0) || !isfinite(communicationStepSize))
        return ERR(c, "%s (%s): fmi2DoStep: step size %g must be positive and finite", MODEL_NAME,
                   c->name, communicationStepSize);
    if (!isfinite(currentCommunicationPoint))
        return ERR(c, "%s (%s): fmi2DoStep: communication point must be finite", MODEL_NAME, c->name);
    model_step(st, communicationStepSize);
    if (st->limited && !st->warned_clamp) {
        st->warned_clamp = 1;
        logf_(c, fmi2Warning, "logStatusWarning",
              "%s (%s): t = %g: rotor-speed clamp active (eq 15); delivered controls differ from "
              "the commanded ones (reported once)", MODEL_NAME, c->name, currentCommunicationPoint);
    }
    st->time = currentCommunicationPoint + communicationStepSize;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component comp) {
    return ERR((Instance *)comp, "%s: fmi2CancelStep: steps are synchronous", MODEL_NAME);
}

fmi2Status fmi2GetStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Status *value) {
    (void)s; (void)value;
    return ERR((Instance *)comp, "%s: fmi2GetStatus: steps are synchronous", MODEL_NAME);
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (s == fmi2LastSuccessfulTime && value) {
        *value = c->st.time;
        return fmi2OK;
    }
    return ERR(c, "%s: fmi2GetRealStatus: status kind %d not provided", MODEL_NAME, (int)s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s; (void)value;
    return ERR((Instance *)comp, "%s: fmi2GetIntegerStatus: not provided", MODEL_NAME);
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Boolean *value) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (s == fmi2Terminated && value) {
        *value = fmi2False;
        return fmi2OK;
    }
    return ERR(c, "%s: fmi2GetBooleanStatus: status kind %d not provided", MODEL_NAME, (int)s);
}

fmi2Status fmi2GetStringStatus(fmi2Component comp, const fmi2StatusKind s, fmi2String *value) {
    (void)s; (void)value;
    return ERR((Instance *)comp, "%s: fmi2GetStringStatus: not provided", MODEL_NAME);
}
