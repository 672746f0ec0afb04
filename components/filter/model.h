/* Kalman filter and adaptive sliding innovation filter (ASIF), paper eq 48-57: pure C99 core.
 *
 * The C port of components/filter/model.py (DiagonalFilter), the readable specification:
 * 12 decoupled scalar filters on A = I12, B = dt, C = I12, u_k of eq 48, Joseph form.
 * No FMI types, no globals, no allocation: one plain struct (copyable with memcpy, no
 * pointers inside) holds parameters, state and diagnostics.
 *
 * Inputs (FILTER_N_INPUTS doubles, the order of VARIABLES in components/filter/shell.py):
 *   <s>_meas for the 12 states s (z of eq 51), then acc_cmd_x, acc_cmd_y, acc_cmd_z,
 *   acc_cmd_phi, acc_cmd_theta, acc_cmd_psi (u_k of eq 48).
 * Outputs (FILTER_N_OUTPUTS doubles, same order): the 12 posterior estimates <s>, innov_<s>,
 *   nis_<s>, gain_<s> (12 each), trace_P, var_<s> (12: the posterior variances).
 * State order s: x, vx, y, vy, z, vz, phi, phi_dot, theta, theta_dot, psi, psi_dot.
 */
#ifndef FILTER_MODEL_H
#define FILTER_MODEL_H

#include <stddef.h>

#define FILTER_N 12
#define FILTER_N_ACC 6
#define FILTER_N_INPUTS (FILTER_N + FILTER_N_ACC)
#define FILTER_N_OUTPUTS (5 * FILTER_N + 1)
/* WINDOW_MAX of model.py: bounds the switching rule's window ring */
#define FILTER_WINDOW_MAX 1000

/* choice parameter `rule`, codes 1..n in the order of model.py's RULES */
enum { FILTER_RULE_VARIABLE_BOUNDARY = 1, FILTER_RULE_SWITCHING = 2 };

typedef struct {
    double Q[FILTER_N];   /* Q_<s>: process-noise variance per step (eq 50) */
    double R[FILTER_N];   /* R_<s>: measurement-noise variance (eq 54-55), > 0 */
    double x0[FILTER_N];  /* <s>_0: initial prior estimate */
    double P0[FILTER_N];  /* P0_<s>: initial prior variance */
    int adaptive;         /* 0: FMU KalmanFilter, 1: FMU ASIF */
    int rule;             /* ASIF: FILTER_RULE_* */
    double gamma;         /* ASIF: innovation standard deviations (docs/filter.md) */
    int window;           /* ASIF, switching rule: window length in samples */
} FilterParams;

typedef struct {
    FilterParams p;
    double rho_fixed[FILTER_N];   /* fixed boundary layer of the variable boundary rule */
    double x[FILTER_N];           /* prior x- at the current communication point */
    double P[FILTER_N];           /* prior P- (diagonal) */
    /* switching rule: ring of the last (window - 1) committed normalised innovations */
    double ring[FILTER_WINDOW_MAX - 1][FILTER_N];
    double wsum[FILTER_N];
    int pos;
    int count;
    long long commits;
    long long switch_count[FILTER_N];  /* committed steps with the gain above the KF's */
} Filter;

/* 0 if the parameters are valid; else nonzero and a message naming the parameter. */
int filter_check(const FilterParams *p, char *msg, size_t n);
/* Prior at t0 from the parameters (which filter_check accepted). */
void filter_init(Filter *m, const FilterParams *p);
/* Posterior of the current measurements (direct feedthrough); the state is unchanged. */
void filter_outputs(Filter *m, const double *inputs, double *outputs);
/* Commit the posterior of `inputs` and predict over h with their acc_cmd (eq 48-50). */
void filter_step(Filter *m, double t, double h, const double *inputs);

#endif
