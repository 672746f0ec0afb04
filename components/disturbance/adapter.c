/*
 * The disturbance and noise generator on the native glue: ModelVariables (generated from
 * components/disturbance/shell.py) <-> the core of components/disturbance/model.c. What
 * DisturbanceGenerator (shell.py) does in Python: no inputs; the outputs d (eq 13, Sec 4.2),
 * w and v (Sec 4.1) at the FMU's current time; a step draws the next noise sample.
 */
#include <string.h>

#include "native.h"

static void params_of(const ModelVariables *v, DisturbanceParams *p) {
    memset(p, 0, sizeof *p);
    p->profile = v->profile;       /* Enumeration values 1..n = the core's codes */
    p->gust_shape = v->gust_shape;
    p->scale = v->scale;
    p->onset = v->onset;
    p->value[0] = v->d_x_value; p->value[1] = v->d_y_value; p->value[2] = v->d_z_value;
    p->value[3] = v->d_phi_value; p->value[4] = v->d_theta_value; p->value[5] = v->d_psi_value;
    p->gust_amplitude[0] = v->gust_x; p->gust_amplitude[1] = v->gust_y; p->gust_amplitude[2] = v->gust_z;
    p->gust_rise_time = v->gust_rise_time;
    p->drag_ratio[0] = v->drag_x; p->drag_ratio[1] = v->drag_y; p->drag_ratio[2] = v->drag_z;
    p->dryden_sigma[0] = v->dryden_sigma_x; p->dryden_sigma[1] = v->dryden_sigma_y;
    p->dryden_sigma[2] = v->dryden_sigma_z;
    p->dryden_length[0] = v->dryden_length_x; p->dryden_length[1] = v->dryden_length_y;
    p->dryden_length[2] = v->dryden_length_z;
    p->dryden_airspeed = v->dryden_airspeed;
    p->seed = v->seed;
    p->process_noise = v->process_noise != 0;
    p->measurement_noise = v->measurement_noise != 0;
    p->Q[0] = v->Q_x; p->Q[1] = v->Q_vx; p->Q[2] = v->Q_y; p->Q[3] = v->Q_vy; p->Q[4] = v->Q_z;
    p->Q[5] = v->Q_vz; p->Q[6] = v->Q_phi; p->Q[7] = v->Q_phi_dot; p->Q[8] = v->Q_theta;
    p->Q[9] = v->Q_theta_dot; p->Q[10] = v->Q_psi; p->Q[11] = v->Q_psi_dot;
    p->R[0] = v->R_x; p->R[1] = v->R_vx; p->R[2] = v->R_y; p->R[3] = v->R_vy; p->R[4] = v->R_z;
    p->R[5] = v->R_vz; p->R[6] = v->R_phi; p->R[7] = v->R_phi_dot; p->R[8] = v->R_theta;
    p->R[9] = v->R_theta_dot; p->R[10] = v->R_psi; p->R[11] = v->R_psi_dot;
}

static void write_outputs(NativeState *s) {
    double out[DISTURBANCE_N_OUTPUTS];
    disturbance_outputs(&s->m.dist, s->time, NULL, out);
    native_write_real_outputs(&s->v, out); /* d (6), w (12), v (12): the declaration order */
}

void model_reset(NativeState *s) { memset(&s->m, 0, sizeof s->m); }

NativeStatus model_check(const NativeState *s, NativeMessage *msg) {
    DisturbanceParams p;
    params_of(&s->v, &p);
    if (disturbance_check(&p, msg->text, sizeof msg->text) != 0) return NATIVE_ERROR;
    return NATIVE_OK;
}

NativeStatus model_initialize(NativeState *s, NativeMessage *msg) {
    DisturbanceParams p;
    (void)msg;
    params_of(&s->v, &p);
    disturbance_init(&s->m.dist, &p);
    write_outputs(s);
    return NATIVE_OK;
}

void model_outputs(NativeState *s) { (void)s; /* no inputs: model_initialize and model_step write them */ }

NativeStatus model_step(NativeState *s, double t, double h, NativeMessage *msg) {
    (void)msg;
    disturbance_step(&s->m.dist, t, h, NULL);
    s->time = t + h; /* the glue sets it too, after the step; the outputs are those at t + h */
    write_outputs(s);
    return NATIVE_OK;
}
