/*
 * The trajectory on the native glue: ModelVariables (generated from components/trajectory/shell.py)
 * <-> the core of components/trajectory/model.c. What Trajectory (shell.py) does in Python: no
 * inputs, the outputs are the reference at the FMU's current time (start time, then t + h).
 */
#include <string.h>

#include "native.h"

static void params_of(const ModelVariables *v, TrajectoryParams *p) {
    memset(p, 0, sizeof *p);
    p->profile = v->profile; /* Enumeration value 1..n = the core's code (PROFILES order) */
    p->center_x = v->center_x; p->center_y = v->center_y; p->center_z = v->center_z;
    p->radius = v->radius; p->omega = v->omega; p->climb_rate = v->climb_rate;
    p->psi0 = v->psi0; p->yaw_rate = v->yaw_rate;
    p->step_x = v->step_x; p->step_y = v->step_y; p->step_z = v->step_z; p->step_psi = v->step_psi;
    p->t_step = v->t_step;
    /* NATIVE_STRING_MAX (4096) < TRAJECTORY_TEXT_MAX: the glue's length limit is the tighter one */
    strcpy(p->waypoints, v->waypoints);
}

static void write_outputs(NativeState *s) {
    double out[TRAJECTORY_N_OUTPUTS];
    trajectory_outputs(&s->m.traj, s->time, NULL, out);
    native_write_real_outputs(&s->v, out);
}

void model_reset(NativeState *s) { memset(&s->m, 0, sizeof s->m); }

NativeStatus model_check(const NativeState *s, NativeMessage *msg) {
    TrajectoryParams p;
    params_of(&s->v, &p);
    if (trajectory_check(&p, msg->text, sizeof msg->text) != 0) return NATIVE_ERROR;
    return NATIVE_OK;
}

NativeStatus model_initialize(NativeState *s, NativeMessage *msg) {
    TrajectoryParams p;
    (void)msg;
    params_of(&s->v, &p);
    trajectory_init(&s->m.traj, &p);
    write_outputs(s);
    return NATIVE_OK;
}

void model_outputs(NativeState *s) { (void)s; /* no inputs: model_initialize and model_step write them */ }

NativeStatus model_step(NativeState *s, double t, double h, NativeMessage *msg) {
    (void)msg;
    trajectory_step(&s->m.traj, t, h, NULL);
    s->time = t + h; /* the glue sets it too, after the step; the outputs are those at t + h */
    write_outputs(s);
    return NATIVE_OK;
}
