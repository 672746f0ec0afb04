/*
 * The backstepping controller on the native glue: ModelVariables (generated from
 * components/controller/shell.py) <-> the core of components/controller/model.c. What
 * BacksteppingController (shell.py) does in Python: every output is direct feedthrough of the
 * inputs and the shunting states (eq 16-47); a step advances the shunting states (eq 16, exact,
 * errors held) and the xi_d_dot reading of eq 36.
 */
#include <string.h>

#include "native.h"

#if NATIVE_N_REAL_INPUTS != CONTROLLER_N_IN || NATIVE_N_REAL_OUTPUTS != CONTROLLER_N_OUT || \
    NATIVE_N_REAL_PARAMETERS != CONTROLLER_N_REAL_PARAMS
#error "the declaration (shell.py) and the core (model.h) disagree on the number of variables"
#endif

static void params_of(const ModelVariables *v, ControllerParams *p) {
    double par[NATIVE_N_REAL_PARAMETERS];
    int k;
    memset(p, 0, sizeof *p);
    /* the Real parameters in declaration order are the core's order (gains, then the vehicle
     * model and tau_xi_d; tests/test_native_models.py compares the names) */
    native_real_parameters(v, par);
    for (k = 0; k < CONTROLLER_N_REAL_PARAMS; k++) *controller_real_param(p, k) = par[k];
    p->law = v->law;           /* Enumeration values 1..n = the core's codes */
    p->xi_d_dot = v->xi_d_dot;
}

void model_reset(NativeState *s) { memset(&s->m, 0, sizeof s->m); }

NativeStatus model_check(const NativeState *s, NativeMessage *msg) {
    ControllerParams p;
    params_of(&s->v, &p);
    if (controller_check(&p, msg->text, sizeof msg->text) != 0) return NATIVE_ERROR;
    return NATIVE_OK;
}

NativeStatus model_initialize(NativeState *s, NativeMessage *msg) {
    ControllerParams p;
    (void)msg;
    params_of(&s->v, &p);
    controller_init(&s->m.ctrl, &p);
    model_outputs(s);
    return NATIVE_OK;
}

void model_outputs(NativeState *s) {
    double in[CONTROLLER_N_IN], out[CONTROLLER_N_OUT];
    native_real_inputs(&s->v, in); /* references (12), states (12): the core's input order */
    controller_outputs(&s->m.ctrl, in, out);
    native_write_real_outputs(&s->v, out);
}

NativeStatus model_step(NativeState *s, double t, double h, NativeMessage *msg) {
    (void)msg;
    /* the glue ran model_outputs on the current inputs before the step (as the Python shell's
     * compute_outputs): the errors it kept are held over the step */
    controller_step(&s->m.ctrl, t, h, NULL);
    return NATIVE_OK;
}
