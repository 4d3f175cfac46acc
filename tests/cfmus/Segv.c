/* Segv: doStep at t >= t_fail writes through a NULL pointer (read from a volatile, so the compiler
 * cannot see it is NULL and turn the store into a trap). */
static int *volatile segv_target = 0;
#define MISBEHAVE_STEP *segv_target = 1
#include "misbehave.h"
