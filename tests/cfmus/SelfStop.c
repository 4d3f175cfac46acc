/* SelfStop: elapsed = t - startTime; at t >= t_end the model ends the simulation itself.
 * FMI 2.0 (section 4.2.3): a step that passes t_end computes up to t_end and returns fmi2Discard,
 * fmi2GetBooleanStatus(fmi2Terminated) is then true and fmi2GetRealStatus(fmi2LastSuccessfulTime) is
 * t_end; a step that ends exactly at t_end completes, and the next one is discarded.
 * FMI 3.0: the step that reaches t_end returns fmi3OK with *terminateSimulation = true and
 * *lastSuccessfulTime = t_end; with earlyReturnAllowed (fmi3InstantiateCoSimulation) and t_end inside the
 * step, also *earlyReturn = true. */
#define STRICT_STOP 0
#define LAX_SETS 0
#include "cfmu.h"

static void model_calc(Inst *m) { F(elapsed) = m->c.time - m->c.startTime; }

static int model_step(Inst *m, double t, double h, double *reached) {
    double eps = 1e-9 * fmax(1.0, fabs(F(t_end)));
    (void)m;
    if (t + h >= F(t_end) - eps) {
        *reached = t + h > F(t_end) + eps ? F(t_end) : t + h;
        return STEP_TERMINATE;
    }
    return STEP_OK;
}

static void model_free(Inst *m) { (void)m; }
