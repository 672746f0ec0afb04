/*
 * The plant on the native glue: ModelVariables (generated from components/plant/shell.py) <->
 * the core of components/plant/model.c. What ProjectSlave/Quadrotor (shell.py) do in Python.
 */
#include <string.h>

#include "native.h"

static void write_outputs(NativeState *s) {
    ModelVariables *v = &s->v;
    double x[12];
    quadrotor_state(&s->m.q, x);
    v->x = x[0]; v->vx = x[1]; v->y = x[2]; v->vy = x[3]; v->z = x[4]; v->vz = x[5];
    v->phi = x[6]; v->phi_dot = x[7]; v->theta = x[8]; v->theta_dot = x[9];
    v->psi = x[10]; v->psi_dot = x[11];
    v->rotor_speed_1 = s->m.q.rotor[0];
    v->rotor_speed_2 = s->m.q.rotor[1];
    v->rotor_speed_3 = s->m.q.rotor[2];
    v->rotor_speed_4 = s->m.q.rotor[3];
}

void model_reset(NativeState *s) { memset(&s->m, 0, sizeof s->m); }

NativeStatus model_check(const NativeState *s, NativeMessage *msg) {
    (void)s; (void)msg; /* every rule is a declared range (shell.py _PARAM_DECL, substeps) */
    return NATIVE_OK;
}

NativeStatus model_initialize(NativeState *s, NativeMessage *msg) {
    const ModelVariables *v = &s->v;
    QuadrotorParams p;
    double x0[12];
    (void)msg;
    p.m = v->m; p.g = v->g; p.Ixx = v->Ixx; p.Iyy = v->Iyy; p.Izz = v->Izz; p.Ir = v->Ir;
    p.l = v->l; p.k_d = v->k_d; p.k_p = v->k_p; p.c_dx = v->c_dx; p.c_dy = v->c_dy; p.c_dz = v->c_dz;
    p.k_dx = v->k_dx; p.k_dy = v->k_dy; p.k_dz = v->k_dz; p.omega_max = v->omega_max;
    x0[0] = v->x_0; x0[1] = v->vx_0; x0[2] = v->y_0; x0[3] = v->vy_0; x0[4] = v->z_0; x0[5] = v->vz_0;
    x0[6] = v->phi_0; x0[7] = v->phi_dot_0; x0[8] = v->theta_0; x0[9] = v->theta_dot_0;
    x0[10] = v->psi_0; x0[11] = v->psi_dot_0;
    quadrotor_init(&s->m.q, &p, v->model == MODEL_RIGID_BODY ? QUADROTOR_RIGID_BODY : QUADROTOR_PAPER, x0,
                   v->substeps);
    s->m.warned_clamp = 0;
    write_outputs(s);
    return NATIVE_OK;
}

void model_outputs(NativeState *s) { (void)s; /* no output depends directly on an input */ }

NativeStatus model_step(NativeState *s, double t, double h, NativeMessage *msg) {
    const ModelVariables *v = &s->v;
    double d[6], w[12];
    (void)t;
    d[0] = v->d_x; d[1] = v->d_y; d[2] = v->d_z; d[3] = v->d_phi; d[4] = v->d_theta; d[5] = v->d_psi;
    w[0] = v->w_x; w[1] = v->w_vx; w[2] = v->w_y; w[3] = v->w_vy; w[4] = v->w_z; w[5] = v->w_vz;
    w[6] = v->w_phi; w[7] = v->w_phi_dot; w[8] = v->w_theta; w[9] = v->w_theta_dot;
    w[10] = v->w_psi; w[11] = v->w_psi_dot;
    quadrotor_step(&s->m.q, h, v->thrust, v->tau_roll, v->tau_pitch, v->tau_yaw, d, w);
    write_outputs(s);
    if (s->m.q.limited && !s->m.warned_clamp) {
        s->m.warned_clamp = 1;
        return native_message(msg, NATIVE_WARNING, "rotor-speed clamp active (eq 15); delivered controls "
                              "differ from the commanded ones (reported once)");
    }
    return NATIVE_OK;
}
