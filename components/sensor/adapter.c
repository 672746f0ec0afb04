/*
 * The sensor on the native glue: ModelVariables (generated from components/sensor/shell.py) <->
 * the core of components/sensor/model.c. What Sensor (shell.py) does in Python: the measured
 * states at the FMU's current time depend directly on the inputs (eq 51, with faults); a step
 * from t commits the outputs at t as the last good values.
 */
#include <string.h>

#include "native.h"

static const char *const FAULT_PARAM[SENSOR_N_KINDS] = {"fault_scale", "fault_bias", "fault_stuck",
                                                       "fault_dropout"};

static int params_of(const ModelVariables *v, SensorParams *p, NativeMessage *msg) {
    const char *text[SENSOR_N_KINDS];
    int k;
    text[SENSOR_FAULT_SCALE] = v->fault_scale; text[SENSOR_FAULT_BIAS] = v->fault_bias;
    text[SENSOR_FAULT_STUCK] = v->fault_stuck; text[SENSOR_FAULT_DROPOUT] = v->fault_dropout;
    memset(p, 0, sizeof *p);
    for (k = 0; k < SENSOR_N_KINDS; k++) {
        if (strlen(text[k]) >= SENSOR_TEXT_MAX) {
            if (msg)
                native_message(msg, NATIVE_ERROR, "parameter '%s': %u characters, expected at most %d "
                               "(a limit of the C core)", FAULT_PARAM[k], (unsigned)strlen(text[k]),
                               SENSOR_TEXT_MAX - 1);
            return 1;
        }
        strcpy(p->fault[k], text[k]);
    }
    p->fault_onset[SENSOR_FAULT_SCALE] = v->fault_scale_onset;
    p->fault_onset[SENSOR_FAULT_BIAS] = v->fault_bias_onset;
    p->fault_onset[SENSOR_FAULT_STUCK] = v->fault_stuck_onset;
    p->fault_onset[SENSOR_FAULT_DROPOUT] = v->fault_dropout_onset;
    return 0;
}

void model_reset(NativeState *s) { memset(&s->m, 0, sizeof s->m); }

NativeStatus model_check(const NativeState *s, NativeMessage *msg) {
    SensorParams p;
    if (params_of(&s->v, &p, msg) != 0) return NATIVE_ERROR;
    if (sensor_check(&p, msg->text, sizeof msg->text) != 0) return NATIVE_ERROR;
    return NATIVE_OK;
}

NativeStatus model_initialize(NativeState *s, NativeMessage *msg) {
    SensorParams p;
    params_of(&s->v, &p, msg);
    sensor_init(&s->m.sensor, &p);
    model_outputs(s);
    return NATIVE_OK;
}

void model_outputs(NativeState *s) {
    double in[SENSOR_N_INPUTS], out[SENSOR_N_OUTPUTS];
    native_real_inputs(&s->v, in); /* x (12), v_x (12): the core's input order */
    sensor_outputs(&s->m.sensor, s->time, in, out);
    native_write_real_outputs(&s->v, out);
}

NativeStatus model_step(NativeState *s, double t, double h, NativeMessage *msg) {
    double in[SENSOR_N_INPUTS];
    (void)msg;
    native_real_inputs(&s->v, in);
    sensor_step(&s->m.sensor, t, h, in); /* the glue recomputes the outputs at t + h when read */
    return NATIVE_OK;
}
