/* Integrator: x' = u, x(0) = x0, integrated with a fixed internal step DT: doStep(h) runs ceil(h/DT)
 * sub-steps of h/ceil(h/DT).  With h = inf it never returns, which the standard allows: the
 * importer's precondition is a finite h > 0.  canHandleVariableCommunicationStepSize is false. */
#define STRICT_STOP 0
#define LAX_SETS 0
#include "cfmu.h"

#define DT 1e-3

static void model_calc(Inst *m) {
    if (m->c.state == S_INSTANTIATED || m->c.state == S_INIT) F(x) = F(x0);
}

static int model_step(Inst *m, double t, double h, double *reached) {
    double n = ceil(h / DT - 1e-9), k, dt;
    (void)t; (void)reached;
    if (n < 1.0) n = 1.0;
    dt = h / n;
    for (k = 0.0; k < n; k += 1.0) F(x) += F(u) * dt;
    return STEP_OK;
}

static void model_free(Inst *m) { (void)m; }
