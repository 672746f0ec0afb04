/* cstep: the master's stepping schedule and exchange in C, written once for both C masters.
 *
 * A bound system is a table of doubles (a slot per exchanged or recorded value) and, per
 * component in the schedule's order, four batched transfers between the table and the FMU, made
 * in the order of system/engine/algorithms.py:
 *
 *   at each point k, t = (t_num0 + k t_inc) / t_den:
 *     phase A  per component, its direct-feedthrough inputs set, then the outputs on them read
 *     the row  [t, table[record]...], linear transforms applied; finite, every bound held
 *     phase B  (not after the last row) every component's held inputs set; then per component
 *              doStep(t, h) and the outputs read after it
 *
 * cloop.c (a CPython extension: the FMUs' functions from fmpy, rows to a Python sink, Ctrl-C and
 * should_stop) and fmi2_master.c (a program: a plan file, dlopen or LoadLibrary, rows as CSV)
 * build the system and plug into the callbacks. Rows are bit for bit the Python loop's
 * (algorithms.python_loop, the reference; tests/test_cloop.py, tests/test_c_system.py): that
 * needs -ffp-contract=off (x * factor + offset rounded twice, as Python does) and the time base
 * in integers below 2^53 (one correctly rounded division, as Python's int / int).
 *
 * C99 and no FMI or Python header: the FMI 2.0 and 3.0 functions are called through C types of
 * their signatures (cstep.c).
 */
#ifndef CSTEP_H
#define CSTEP_H

#include <stddef.h>

typedef void (*cstep_fn)(void); /* an FMU's function; cast to its FMI type at the call */

typedef struct {
    size_t j;              /* which value of a transfer, or which column of a row (0 is the time) */
    double factor, offset; /* x * factor + offset */
} cstep_transform;

/* One batched call; n == 0: none. An input transfer copies its sources from the table into values
 * and sets them; an output transfer gets values and copies them into table[lo, lo + n). */
typedef struct {
    size_t n, lo, n_tf;
    unsigned int *vrs;
    double *values;
    size_t *src;         /* inputs: the table slot of each value */
    cstep_transform *tf; /* inputs: the values of links with a linear transformation */
} cstep_transfer;

typedef struct {
    int fmi3;                   /* FMI 3.0 calls, else FMI 2.0 */
    void *inst;
    cstep_fn set, get, do_step; /* fmi2SetReal, fmi2GetReal, fmi2DoStep or their fmi3 Float64 peers */
    cstep_transfer direct_in, direct_out, held_in, step_out;
} cstep_component;

typedef struct {
    size_t slot;
    double low, high, factor, offset; /* low <= table[slot] * factor + offset <= high */
} cstep_bound;

typedef struct {
    double *table;
    cstep_component *comps; /* in the schedule's order */
    size_t *record;         /* column j + 1 of a row is table[record[j]] */
    cstep_transform *row_tf;
    cstep_bound *bounds;
    size_t n_table, n_comps, n_record, n_row_tf, n_bounds;
} cstep_system;

/* Building, from a zeroed cstep_system, the table first: 0, or CSTEP_NO_ROOM (out of memory) or
 * CSTEP_BAD_SLOT (a slot outside the table; an output's slot not the one after its previous). A
 * new component is zeroed and valid until the next one is added. A transform is kept only when
 * it is not (1, 0), as the Python loop keeps it. */
enum { CSTEP_NO_ROOM = -1, CSTEP_BAD_SLOT = -2 };
int cstep_table(cstep_system *s, size_t n);
cstep_component *cstep_add_component(cstep_system *s);
int cstep_add_input(const cstep_system *s, cstep_transfer *t, unsigned int vr, size_t src, double factor,
                    double offset);
int cstep_add_output(const cstep_system *s, cstep_transfer *t, unsigned int vr, size_t slot);
int cstep_add_record(cstep_system *s, size_t slot, double factor, double offset);
int cstep_add_bound(cstep_system *s, size_t slot, double low, double high, double factor, double offset);
void cstep_free(cstep_system *s);

/* 1 if t_k is exact for k = 0..n_steps (|t_num0| + n_steps t_inc < 2^53, 0 < t_den < 2^53) */
int cstep_time_exact(long long n_steps, long long t_num0, long long t_inc, long long t_den);
double cstep_time(long long k, long long t_num0, long long t_inc, long long t_den);

/* what ended a run (the codes cloop.py reads), and which call of component `index` failed */
enum { CSTEP_DONE, CSTEP_CALL_FAILED, CSTEP_ROW_CHECK, CSTEP_STOP, CSTEP_TERMINATE, CSTEP_ABORTED,
       CSTEP_NO_MEMORY };
enum { CSTEP_DIRECT_SET, CSTEP_DIRECT_GET, CSTEP_HELD_SET, CSTEP_DO_STEP, CSTEP_STEP_GET };

typedef struct {
    int code;     /* CSTEP_DONE: k == n_steps; else at point k */
    long long k;
    int kind;     /* CSTEP_CALL_FAILED, CSTEP_TERMINATE: the call */
    size_t index; /* its component */
    int status;   /* its FMI status (3 for an FMI 3.0 doStep that asked to terminate) */
} cstep_result;

/* Only rows is required. A nonzero return of rows, before or progress, or a negative one of stop,
 * ends the run with CSTEP_ABORTED (the binding knows why). The rows computed before any end reach
 * rows, except after a failure of rows itself. */
typedef struct {
    void *ctx;
    size_t block_rows; /* rows per call of rows */
    int (*rows)(void *ctx, const double *rows, size_t n_rows, size_t n_cols);
    int (*before)(void *ctx);                                      /* first at every point */
    int (*stop)(void *ctx);                                        /* after a row but the last: 1 stops */
    int (*progress)(void *ctx, long long done, long long n_steps); /* after every step */
} cstep_callbacks;

/* What the core is doing, for a guard that runs when the process crashes, or when a stop request
 * finds it inside an FMU call that does not return (cloop.c): the rows it holds that have not
 * reached `rows` yet, and the call under way (kind -1: none). Written by cstep_run only, read
 * without a lock by a signal handler or another thread; nothing of a run depends on it. */
typedef struct {
    const double *rows;
    size_t n_rows, n_cols;
    size_t index;
    int kind;
    long long k;
} cstep_state;
extern volatile cstep_state cstep_now;

/* k = 0..n_steps; the time base must be exact (cstep_time_exact) */
cstep_result cstep_run(cstep_system *s, long long n_steps, double h, long long t_num0, long long t_inc,
                       long long t_den, const cstep_callbacks *cb);

/* The initial exchange (algorithms.GaussSeidel / Jacobi.initial_values): the outputs read after
 * the step, phase A, the held inputs; then `passes` times the step outputs and the held inputs
 * (Jacobi's consistent values: one pass per component). */
cstep_result cstep_initial(cstep_system *s, size_t passes);

int cstep_get(const cstep_component *c, cstep_transfer *t, double *table); /* its FMI status */
void cstep_row(const cstep_system *s, double t, double *row);

#endif
