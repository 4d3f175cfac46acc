/* ExitStep: doStep at t >= t_fail calls exit(3). */
#define MISBEHAVE_STEP exit(3)
#include "misbehave.h"
