/* Spin: doStep at t >= t_fail loops forever (a volatile counter, so that the loop is kept). */
static volatile unsigned long spin_counter;
#define MISBEHAVE_STEP for (;;) spin_counter++
#include "misbehave.h"
