/* Kalman filter and ASIF, paper eq 48-57: the C port of components/filter/model.py.
 *
 * Bit-identity with the Python model: same operation order and parenthesisation, the libm
 * functions Python's math uses (sqrt, fabs, copysign); build with -std=c99 -O2
 * -ffp-contract=off (no FMA contraction), no -ffast-math. See docs/filter.md "C core".
 */
#include "model.h"

#include <math.h>
#include <stdio.h>
#include <string.h>

/* bounds of the parameter declarations in components/filter/shell.py */
#define VAR_MAX 1e100      /* Q, R, P0: S = P + R stays finite */
#define R_MIN 1e-300       /* R > 0: S = P + R stays positive */
#define GAMMA_MIN 1e-3
#define GAMMA_MAX 1e3
/* model.py: predicted means clamped here; normalised innovations clipped in the window */
#define X_LIMIT 1e300
#define NU_LIMIT 1e6

static const char *const STATE_NAMES[FILTER_N] = {
    "x", "vx", "y", "vy", "z", "vz",
    "phi", "phi_dot", "theta", "theta_dot", "psi", "psi_dot",
};

typedef struct {               /* result of one measurement update (not committed) */
    double x[FILTER_N];        /* posterior estimate */
    double P[FILTER_N];        /* posterior variances */
    double innov[FILTER_N];    /* z - C x- (eq 51) */
    double nis[FILTER_N];      /* innov / sqrt(S) */
    double gain[FILTER_N];     /* diagonal of K */
    double nuc[FILTER_N];      /* normalised innovations as stored in the window */
    int switched[FILTER_N];    /* gain above the KF's */
} Posterior;

static int check_range(const char *prefix, const double *v, double lo, double hi,
                       char *msg, size_t n)
{
    int i;
    for (i = 0; i < FILTER_N; i++) {
        char name[32];
        if (strcmp(prefix, "_0") == 0)
            snprintf(name, sizeof name, "%s_0", STATE_NAMES[i]);
        else
            snprintf(name, sizeof name, "%s_%s", prefix, STATE_NAMES[i]);
        if (!isfinite(v[i])) {
            snprintf(msg, n, "parameter '%s' must be finite, got %.17g", name, v[i]);
            return 1;
        }
        if (v[i] < lo) {
            snprintf(msg, n, "parameter '%s' = %.17g is below its minimum %.17g", name, v[i], lo);
            return 1;
        }
        if (v[i] > hi) {
            snprintf(msg, n, "parameter '%s' = %.17g is above its maximum %.17g", name, v[i], hi);
            return 1;
        }
    }
    return 0;
}

int filter_check(const FilterParams *p, char *msg, size_t n)
{
    if (check_range("Q", p->Q, 0.0, VAR_MAX, msg, n)
        || check_range("R", p->R, R_MIN, VAR_MAX, msg, n)
        || check_range("_0", p->x0, -INFINITY, INFINITY, msg, n)
        || check_range("P0", p->P0, 0.0, VAR_MAX, msg, n))
        return 1;
    if (p->adaptive != 0 && p->adaptive != 1) {
        snprintf(msg, n, "'adaptive' must be 0 (KalmanFilter) or 1 (ASIF), got %d", p->adaptive);
        return 1;
    }
    if (!p->adaptive)
        return 0;
    if (p->rule != FILTER_RULE_VARIABLE_BOUNDARY && p->rule != FILTER_RULE_SWITCHING) {
        snprintf(msg, n, "parameter 'rule' = %d is not one of 1 (variable_boundary), "
                 "2 (switching)", p->rule);
        return 1;
    }
    if (!isfinite(p->gamma)) {
        snprintf(msg, n, "parameter 'gamma' must be finite, got %.17g", p->gamma);
        return 1;
    }
    if (p->gamma < GAMMA_MIN || p->gamma > GAMMA_MAX) {
        snprintf(msg, n, "parameter 'gamma' = %.17g is outside [%g, %g]", p->gamma,
                 GAMMA_MIN, GAMMA_MAX);
        return 1;
    }
    if (p->window < 1 || p->window > FILTER_WINDOW_MAX) {
        snprintf(msg, n, "parameter 'window' = %d is outside [1, %d]", p->window,
                 FILTER_WINDOW_MAX);
        return 1;
    }
    return 0;
}

/* model.py fixed_boundary: gamma sqrt(S_ss) / K_ss from the steady-state scalar Riccati
 * solution (riccati_steady_state); inf when K_ss = 0 (q = 0). */
static double fixed_boundary(double q, double r, double gamma)
{
    double p_prior = 0.5 * (q + sqrt(q * q + 4.0 * q * r));
    double k_ss = p_prior / (p_prior + r);
    if (!(k_ss > 0.0))
        return INFINITY;
    return gamma * sqrt(p_prior + r) / k_ss;
}

void filter_init(Filter *m, const FilterParams *p)
{
    int i;
    memset(m, 0, sizeof *m);
    m->p = *p;
    for (i = 0; i < FILTER_N; i++) {
        m->x[i] = p->x0[i];
        m->P[i] = p->P0[i];
        m->rho_fixed[i] = fixed_boundary(p->Q[i], p->R[i], p->gamma);
    }
}

/* DiagonalFilter.update: posterior from the prior and z (eq 51-57); pure. */
static void update(const Filter *m, const double *z, Posterior *o)
{
    const int vbl = m->p.adaptive && m->p.rule == FILTER_RULE_VARIABLE_BOUNDARY;
    const int switching = m->p.adaptive && m->p.rule == FILTER_RULE_SWITCHING;
    const double gamma = m->p.gamma;
    const double inv_sqrt_win = 1.0 / sqrt((double)(m->count + 1));
    int i;
    for (i = 0; i < FILTER_N; i++) {
        const double xi = m->x[i], pi = m->P[i], ri = m->p.R[i], zi = z[i];
        const double e = zi - xi;                    /* eq 51: innovation, C = I */
        const double s = pi + ri;                    /* eq 55: S = C P- C^T + R */
        const double nu = e / sqrt(s);
        double k, nuc;
        int active;
        if (vbl) {
            double kb;
            k = pi / s;                              /* eq 56-57: |z~| / rho_opt = P-/S */
            kb = fabs(e) / m->rho_fixed[i];          /* SIF gain on the fixed boundary */
            active = kb > k;                         /* SVSF-VBL: rho = min(rho_opt, rho_fixed) */
            if (active)
                k = kb < 1.0 ? kb : 1.0;             /* eq 52: sat */
            nuc = nu;
        } else if (switching) {
            const double ae = fabs(e);
            if (pi <= 0.0) {
                k = 0.0;                             /* P- = 0: prediction exact, K = 0 */
            } else if (ae > 0.0 && ae < INFINITY) {
                const double rho = s / pi * ae;      /* eq 56: S (S - R)^-1 |z~| */
                k = ae / rho;                        /* eq 57: |z~| rho^-1 */
                if (k > 1.0)                         /* eq 52: sat */
                    k = 1.0;
            } else {
                k = pi / s;                          /* limit of eq 56-57 as |z~| -> 0 */
            }
            nuc = (-NU_LIMIT < nu && nu < NU_LIMIT) ? nu : copysign(NU_LIMIT, nu);
            active = fabs(nu) > gamma || fabs(m->wsum[i] + nuc) * inv_sqrt_win > gamma;
            if (active)
                k = 1.0;                             /* boundary collapses: sat = 1, K = C+ */
        } else {
            k = pi / s;                              /* Kalman gain P- C^T S^-1 */
            nuc = nu;
            active = 0;
        }
        if (k == 1.0) {
            o->x[i] = zi;                            /* eq 53 with K = 1: x+ = z */
            o->P[i] = ri;                            /* eq 54 with K = 1: P+ = R */
        } else {
            const double om = 1.0 - k;
            o->x[i] = (1.0 - k) * xi + k * zi;       /* eq 53: x- + K z~ (convex form) */
            o->P[i] = om * om * pi + k * k * ri;     /* eq 54: Joseph form */
        }
        o->innov[i] = e;
        o->nis[i] = nu;
        o->gain[i] = k;
        o->nuc[i] = nuc;
        o->switched[i] = active;
    }
}

/* DiagonalFilter._commit_window: the switching rule's ring of normalised innovations. */
static void commit_window(Filter *m, const Posterior *o)
{
    const int cap = m->p.window - 1;
    double *slot;
    int i;
    if (cap <= 0)
        return;
    slot = m->ring[m->pos];
    if (m->count == cap) {
        for (i = 0; i < FILTER_N; i++)
            m->wsum[i] += o->nuc[i] - slot[i];
    } else {
        for (i = 0; i < FILTER_N; i++)
            m->wsum[i] += o->nuc[i];
        m->count += 1;
    }
    for (i = 0; i < FILTER_N; i++)
        slot[i] = o->nuc[i];
    m->pos = (m->pos + 1) % cap;
    m->commits += 1;
    if (m->commits % 1000 == 0) {              /* remove round-off drift of the running sums */
        for (i = 0; i < FILTER_N; i++) {
            double acc = 0.0;
            int j;
            for (j = 0; j < m->count; j++)
                acc += m->ring[j][i];
            m->wsum[i] = acc;
        }
    }
}

void filter_outputs(Filter *m, const double *inputs, double *outputs)
{
    Posterior o;
    double tr = 0.0;
    int i;
    update(m, inputs, &o);
    for (i = 0; i < FILTER_N; i++) {
        outputs[i] = o.x[i];
        outputs[FILTER_N + i] = o.innov[i];
        outputs[2 * FILTER_N + i] = o.nis[i];
        outputs[3 * FILTER_N + i] = o.gain[i];
        tr += o.P[i];                          /* sum(post.P), left to right */
        outputs[4 * FILTER_N + 1 + i] = o.P[i];  /* var_<s>: posterior variance (eq 54) */
    }
    outputs[4 * FILTER_N] = tr;
}

void filter_step(Filter *m, double t, double h, const double *inputs)
{
    const double *a = inputs + FILTER_N;       /* acc_cmd_* */
    Posterior o;
    double u[FILTER_N];
    int i;
    (void)t;
    update(m, inputs, &o);
    /* eq 48: position/angle rows take the estimated rate, rate rows the commanded acceleration */
    u[0] = o.x[1];  u[1] = a[0];  u[2] = o.x[3];  u[3] = a[1];
    u[4] = o.x[5];  u[5] = a[2];  u[6] = o.x[7];  u[7] = a[3];
    u[8] = o.x[9];  u[9] = a[4];  u[10] = o.x[11]; u[11] = a[5];
    for (i = 0; i < FILTER_N; i++) {
        double v = o.x[i] + h * u[i];          /* eq 49: A = I, B = dt */
        if (!(-X_LIMIT <= v && v <= X_LIMIT))
            v = v > 0.0 ? X_LIMIT : -X_LIMIT;
        m->x[i] = v;
        m->P[i] = o.P[i] + m->p.Q[i];          /* eq 50: A P A^T + Q, A = I */
    }
    if (m->p.adaptive)
        for (i = 0; i < FILTER_N; i++)
            if (o.switched[i])
                m->switch_count[i] += 1;
    if (m->p.adaptive && m->p.rule == FILTER_RULE_SWITCHING)
        commit_window(m, &o);
}
