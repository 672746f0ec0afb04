/* First-order lag y' = (k u - y) / tau: the template's C core (components/template/model.py in C).
 *
 * Plain functions over a plain struct, no FMI: the adapter (adapter.c) maps the FMU's variables
 * onto it. The arithmetic is model.py's, operation for operation, so the native FMU gives the
 * Python FMU's numbers bit for bit (built with -ffp-contract=off, libm's exp). */
#ifndef TEMPLATE_MODEL_H
#define TEMPLATE_MODEL_H

typedef enum { LAG_EXACT = 1, LAG_EULER = 2 } LagMethod; /* the Enumeration's values, model.py METHODS */

typedef struct {
    double tau, gain, y;
    LagMethod method;
} LagModel;

void lag_init(LagModel *m, double tau, double gain, double y0, LagMethod method);
/* y over one step of length h with u held (model.py LagModel.advance) */
double lag_advance(LagModel *m, double u, double h);

#endif
