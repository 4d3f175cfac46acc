/* Abort: doStep at t >= t_fail calls abort() (SIGABRT). */
#define MISBEHAVE_STEP abort()
#include "misbehave.h"
