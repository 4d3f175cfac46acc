/* ExitFree: runs normally and calls exit(0) in fmi2FreeInstance. */
#define MISBEHAVE_FREE exit(0)
#include "misbehave.h"
