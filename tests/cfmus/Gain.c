/* Gain: y = k*u + offset, direct feedthrough from u; k and offset fixed parameters.
 * Accepts with OK what FMI 2.0 makes the importer's error (setting the output, or a fixed
 * parameter after initialization): the FMU may accept those calls. */
#define STRICT_STOP 0
#define LAX_SETS 1
#include "cfmu.h"

static void model_calc(Inst *m) { F(y) = F(k) * F(u) + F(offset); }

static int model_step(Inst *m, double t, double h, double *reached) {
    (void)m; (void)t; (void)h; (void)reached;
    return STEP_OK;
}

static void model_free(Inst *m) { (void)m; }
