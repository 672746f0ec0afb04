/*
 * The Kalman filter and the ASIF on the native glue: ModelVariables (generated from
 * components/filter/shell.py, class KalmanFilter or ASIF) <-> the core of
 * components/filter/model.c. One model file for both: the ASIF's declaration has `rule`,
 * `gamma` and `window` (NATIVE_HAS_rule), the Kalman filter's has not. What FilterSlave
 * (shell.py) does in Python: the outputs are the posterior of the current measurements
 * (eq 51-57, direct feedthrough of <s>_meas); a step commits it and predicts over h with the
 * acc_cmd inputs (u_k of eq 48, eq 48-50).
 */
#include <string.h>

#include "native.h"

#if NATIVE_N_REAL_INPUTS != FILTER_N_INPUTS || NATIVE_N_REAL_OUTPUTS != FILTER_N_OUTPUTS
#error "the declaration (shell.py) and the core (model.h) disagree on the number of variables"
#endif

static void params_of(const ModelVariables *v, FilterParams *p) {
    double par[NATIVE_N_REAL_PARAMETERS];
    int i;
    memset(p, 0, sizeof *p);
    native_real_parameters(v, par); /* Q_<s> (12), R_<s> (12), <s>_0 (12), P0_<s> (12)[, gamma] */
    for (i = 0; i < FILTER_N; i++) {
        p->Q[i] = par[i];
        p->R[i] = par[FILTER_N + i];
        p->x0[i] = par[2 * FILTER_N + i];
        p->P0[i] = par[3 * FILTER_N + i];
    }
#ifdef NATIVE_HAS_rule
    p->adaptive = 1;
    p->rule = v->rule;     /* Enumeration value 1..n = the core's code (RULES order) */
    p->gamma = v->gamma;
    p->window = v->window;
#else
    p->adaptive = 0;
#endif
}

void model_reset(NativeState *s) { memset(&s->m, 0, sizeof s->m); }

NativeStatus model_check(const NativeState *s, NativeMessage *msg) {
    FilterParams p;
    params_of(&s->v, &p);
    if (filter_check(&p, msg->text, sizeof msg->text) != 0) return NATIVE_ERROR;
    return NATIVE_OK;
}

NativeStatus model_initialize(NativeState *s, NativeMessage *msg) {
    FilterParams p;
    (void)msg;
    params_of(&s->v, &p);
    filter_init(&s->m.filter, &p);
    model_outputs(s);
    return NATIVE_OK;
}

void model_outputs(NativeState *s) {
    double in[FILTER_N_INPUTS], out[FILTER_N_OUTPUTS];
    native_real_inputs(&s->v, in); /* <s>_meas (12), acc_cmd_* (6): the core's input order */
    filter_outputs(&s->m.filter, in, out);
    native_write_real_outputs(&s->v, out);
}

NativeStatus model_step(NativeState *s, double t, double h, NativeMessage *msg) {
    double in[FILTER_N_INPUTS];
    (void)msg;
    native_real_inputs(&s->v, in);
    filter_step(&s->m.filter, t, h, in);
    return NATIVE_OK;
}
