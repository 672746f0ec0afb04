/* The template's C core: see model.h (ours, not the paper's: no paper equation to cite). */
#include <math.h>

#include "model.h"

void lag_init(LagModel *m, double tau, double gain, double y0, LagMethod method) {
    m->tau = tau;
    m->gain = gain;
    m->y = y0;
    m->method = method;
}

double lag_advance(LagModel *m, double u, double h) {
    double target = m->gain * u;
    if (m->method == LAG_EXACT)
        m->y = target + (m->y - target) * exp(-h / m->tau); /* exact for u held over the step */
    else
        m->y = m->y + h * (target - m->y) / m->tau; /* explicit Euler */
    return m->y;
}
