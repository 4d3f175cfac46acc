/* StopStrict: y = u + t (a ramp plus its input); refuses a step past stopTime (of fmi2SetupExperiment / fmi3EnterInitializationMode)
 * with Error and a log message.  Both are compliant. */
#define STRICT_STOP 1
#define LAX_SETS 0
#include "cfmu.h"

static void model_calc(Inst *m) { F(y) = F(u) + m->c.time; }

static int model_step(Inst *m, double t, double h, double *reached) {
    (void)m; (void)t; (void)h; (void)reached;
    return STEP_OK;
}

static void model_free(Inst *m) { (void)m; }
