/*
 * The template on the native glue: ModelVariables (generated from components/template/shell.py)
 * <-> the core of model.c. What TemplateLag (shell.py) does in Python: the five model_*
 * functions of components/native/native.h. Copy it with the folder.
 */
#include <string.h>

#include "native.h"

void model_reset(NativeState *s) { memset(&s->m, 0, sizeof s->m); }

NativeStatus model_check(const NativeState *s, NativeMessage *msg) {
    (void)s; (void)msg; /* tau > 0 and the method's items are declared ranges: the glue checks them */
    return NATIVE_OK;
}

NativeStatus model_initialize(NativeState *s, NativeMessage *msg) {
    ModelVariables *v = &s->v;
    (void)msg;
    /* METHOD_EXACT, METHOD_EULER: generated from the Enumeration's items (variables.h) */
    lag_init(&s->m.lag, v->tau, v->gain, v->y0, v->method == METHOD_EXACT ? LAG_EXACT : LAG_EULER);
    v->y = s->m.lag.y;
    return NATIVE_OK;
}

void model_outputs(NativeState *s) { (void)s; /* y depends on no input directly */ }

NativeStatus model_step(NativeState *s, double t, double h, NativeMessage *msg) {
    (void)t; (void)msg;
    s->v.y = lag_advance(&s->m.lag, s->v.u, h);
    return NATIVE_OK;
}
