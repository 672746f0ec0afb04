/* Reference trajectory as a pure C core (the native build of model.py).
 *
 * Outputs, in the order of shell.py's VARIABLES (model.py REFERENCE_NAMES): x_d, vx_d,
 * ax_d, y_d, vy_d, ay_d, z_d, vz_d, az_d, psi_d, psi_dot_d, psi_ddot_d. No inputs, no
 * state. C99, libc and libm only; no globals, no allocation; a Trajectory is plain data.
 * Build with components/native/parse_float.c (-I components/native). */
#ifndef TRAJECTORY_MODEL_H
#define TRAJECTORY_MODEL_H

#include <stddef.h>

#define TRAJECTORY_N_INPUTS 0
#define TRAJECTORY_N_OUTPUTS 12
#define TRAJECTORY_MAX_WAYPOINTS 256   /* a limit of the C core (Python has none) */
#define TRAJECTORY_TEXT_MAX 8192       /* longest waypoints text, with its terminating NUL */

/* int codes of `profile`: 1..n in the order of model.py's PROFILES */
enum {
    TRAJECTORY_HELIX = 1, TRAJECTORY_HOVER, TRAJECTORY_STEP, TRAJECTORY_CIRCLE,
    TRAJECTORY_FIGURE_EIGHT, TRAJECTORY_WAYPOINTS
};

typedef struct {
    int profile;
    double center_x, center_y, center_z;   /* m */
    double radius;                          /* m */
    double omega;                           /* rad/s */
    double climb_rate;                      /* m/s */
    double psi0, yaw_rate;                  /* rad, rad/s */
    double step_x, step_y, step_z, step_psi;
    double t_step;                          /* s */
    char waypoints[TRAJECTORY_TEXT_MAX];    /* 't x y z psi; ...', NUL-terminated ASCII */
} TrajectoryParams;

typedef struct {
    TrajectoryParams p;
    int n_waypoints;
    double wp[TRAJECTORY_MAX_WAYPOINTS][5];  /* t x y z psi, strictly increasing t */
} Trajectory;

/* 0 when the parameters are valid; else nonzero and a message naming the parameter */
int trajectory_check(const TrajectoryParams *p, char *msg, size_t n);
/* waypoints parsed from p (checked) */
void trajectory_init(Trajectory *m, const TrajectoryParams *p);
/* the 12 reference values at time t (inputs unused, may be NULL) */
void trajectory_outputs(const Trajectory *m, double t, const double *inputs, double *outputs);
/* no state: nothing to do */
void trajectory_step(Trajectory *m, double t, double h, const double *inputs);

size_t trajectory_params_size(void);  /* sizeof(TrajectoryParams), for bindings */
size_t trajectory_size(void);         /* sizeof(Trajectory) */

#endif
