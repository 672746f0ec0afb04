/*
 * Backstepping sliding mode controller of the paper (eq 16-48), pure C99 core.
 *
 * The port of components/controller/model.py (the readable specification):
 * both laws (bioinspired: shunting models eq 16-18 solved exactly over each step;
 * conventional: sat(e; -D, B) of the raw errors, Sec 4), thrust/torque limits from
 * omega_max, the three readings of xi_d_dot in eq 36. No FMI types, no globals, no
 * allocation; Controller is copyable with memcpy (FMU state = a byte copy).
 *
 * Inputs and outputs are flat double arrays in the order of the Python FMU's
 * declaration (VARIABLES of components/controller/shell.py):
 *   inputs  (24): x_d vx_d ax_d y_d vy_d ay_d z_d vz_d az_d psi_d psi_dot_d psi_ddot_d
 *                 x vx y vy z vz phi phi_dot theta theta_dot psi psi_dot
 *   outputs (25): thrust tau_roll tau_pitch tau_yaw acc_cmd_x acc_cmd_y acc_cmd_z
 *                 acc_cmd_phi acc_cmd_theta acc_cmd_psi phi_d theta_d saturated
 *                 Vs1_x Vs1_y Vs1_z Vs2_x Vs2_y Vs2_z Vs3_phi Vs3_theta Vs3_psi
 *                 Vs4_phi Vs4_theta Vs4_psi
 * Real parameters (65), declaration order: the 48 gains A1_x A1_y A1_z B1_x ... K4_psi
 * (level, then letter A B D K, then axis), then m g Ixx Iyy Izz Ir l k_d k_p c_dx c_dy
 * c_dz k_dx k_dy k_dz omega_max tau_xi_d; controller_real_param() maps an index to its
 * field. Choice parameters as int codes 1..n in the order of the Python `choices`.
 *
 * Build for bit-identity with the Python model: -O2 -std=c99 -ffp-contract=off
 * -fno-builtin-sin -fno-builtin-cos, no -ffast-math.
 */
#ifndef CONTROLLER_MODEL_H
#define CONTROLLER_MODEL_H

#include <stddef.h>

#define CONTROLLER_N_IN 24
#define CONTROLLER_N_OUT 25
#define CONTROLLER_N_REAL_PARAMS 65
#define CONTROLLER_N_GAINS 48

/* law (shell.py str_par "law") */
enum { CONTROLLER_LAW_BIOINSPIRED = 1, CONTROLLER_LAW_CONVENTIONAL = 2 };
/* xi_d_dot (model.py XI_D_DOT_READINGS); DROPPED is not the paper's reading */
enum { CONTROLLER_XI_D_DOT_DIFFERENCE = 1, CONTROLLER_XI_D_DOT_FILTERED = 2,
       CONTROLLER_XI_D_DOT_DROPPED = 3 };

typedef struct {
    /* Table 2 gains in the model's error order: level 1 x y z, level 2 x y z,
     * level 3 phi theta psi, level 4 phi theta psi (index into V) */
    double A[12], B[12], D[12], K[12];
    /* the controller's model of the vehicle (Table 1) and its options */
    double m, g, Ixx, Iyy, Izz, Ir, l, k_d, k_p, c_dx, c_dy, c_dz, k_dx, k_dy, k_dz;
    double omega_max;   /* rad/s, 0: no limit */
    double tau_xi_d;    /* s, used by xi_d_dot = FILTERED */
    int law;            /* CONTROLLER_LAW_* */
    int xi_d_dot;       /* CONTROLLER_XI_D_DOT_* */
} ControllerParams;

typedef struct {
    ControllerParams p;
    double V[12];        /* shunting states (bioinspired) */
    double e[12];        /* errors of the last controller_outputs, held by the step */
    double xi_d[2];      /* phi_d, theta_d of the last controller_outputs */
    double q[2];         /* FILTERED: filter state */
    int q_valid;         /* FILTERED: 0 until the first step */
    double xi_prev[2];   /* DIFFERENCE: phi_d, theta_d of the previous step */
    double h_prev;       /* DIFFERENCE: length of the previous step */
    int prev_valid;      /* DIFFERENCE: 0 until the first step */
    double out[CONTROLLER_N_OUT];   /* outputs of the last controller_outputs */
} Controller;

/* Real parameter k (0..64, declaration order above): its field, name, unit, minimum. */
double *controller_real_param(ControllerParams *p, int k);
const char *controller_real_param_name(int k);
const char *controller_real_param_unit(int k);
double controller_real_param_min(int k);

/* 0 if valid; else nonzero and a message naming the parameter and what was expected. */
int controller_check(const ControllerParams *p, char *msg, size_t n);

/* Copy the parameters and zero the state (also the reset). */
void controller_init(Controller *m, const ControllerParams *p);

/* Direct feedthrough: outputs from the inputs at t_k and the state (V_s at t_k). Keeps
 * the errors and phi_d, theta_d for the next step; m->out gets a copy of the outputs. */
void controller_outputs(Controller *m, const double *inputs, double *outputs);

/* Advance over [t, t + h]: shunting states (eq 16, exact, errors held) and the state of
 * the xi_d_dot reading. With inputs != NULL the errors are first recomputed from them
 * (the same values controller_outputs gives); with NULL those of the last
 * controller_outputs are used, as model.py's advance(). */
void controller_step(Controller *m, double t, double h, const double *inputs);

#endif
