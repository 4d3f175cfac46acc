/* fmi2host: a small FMI 2.0 co-simulation host, for tests/test_chost.py.
 *
 * It runs one FMU the way the common C hosts do (the FMU Compliance Checker
 * built on the FMI Library, the Reference-FMUs' fmusim):
 *
 *   fmi2Instantiate, fmi2SetupExperiment, fmi2EnterInitializationMode,
 *   [sets], fmi2ExitInitializationMode, fmi2DoStep to the stop time,
 *   fmi2Terminate, fmi2FreeInstance
 *
 * and, as real hosts do, it still calls fmi2Terminate and fmi2FreeInstance
 * after an error or a discard.  Options add the abuse cases of the
 * compliance suite.  Its logger treats the message as a printf format (as
 * every FMI 2.0 host must) and then expands the FMI Library's value
 * reference escapes ("#r12#", "##" for '#'); a '#' that starts no valid
 * escape counts as a logger warning, as in the FMI Library.
 *
 * Output, one record per line (parsed by the test):
 *   CALL <function> <status>
 *   LOG <status> <category> <message>
 *   LOGWARN <text>              a bad '#' escape (the FMI Library would warn)
 *   GET <r|i|b> <vr> <value>
 *   DONE                        the host reached its end: exit status 0
 *
 * Usage:
 *   fmi2host LIB GUID RESOURCE_URI START STOP STEP [options]
 *     --set-init T:VR=VALUE     set before fmi2ExitInitializationMode (T = r, i or b)
 *     --set-step T:VR=VALUE     set after fmi2ExitInitializationMode
 *     --get T:VR                read after the run (before fmi2Terminate)
 *     --step-before-init        an fmi2DoStep right after fmi2Instantiate
 *     --first-step H            try one doStep of size H first: if refused, the normal grid
 *                               follows; if accepted, no more steps
 *     --terminate-twice         fmi2Terminate a second time
 *     --garbage-state           fmi2DeSerializeFMUstate of junk bytes, then fmi2SetFMUstate
 *     --reset                   fmi2Reset after the run, then the whole sequence again
 *                               (without the sets and the state abuse of the first round)
 *     --no-setup-stop           setupExperiment without a stop time
 *
 * Compile: cc -I <fmpy>/c-code -o fmi2host fmi2host.c -ldl
 */
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <ctype.h>

#include "fmi2FunctionTypes.h"

static void emit_message(const char *msg) {
    /* FMI Library style: "#<t><vr>#" is a value reference, "##" is '#' */
    char out[8192];
    size_t n = 0;
    for (const char *p = msg; *p && n + 32 < sizeof out; p++) {
        if (*p != '#') { out[n++] = (*p == '\n') ? ' ' : *p; continue; }
        if (p[1] == '#') { out[n++] = '#'; p++; continue; }
        const char *q = p + 1;
        if (*q == 'r' || *q == 'i' || *q == 'b' || *q == 's') {
            const char *d = q + 1;
            while (isdigit((unsigned char)*d)) d++;
            if (d > q + 1 && *d == '#') { n += (size_t)snprintf(out + n, sizeof out - n, "<vr %.*s>", (int)(d - q), q); p = d; continue; }
        }
        printf("LOGWARN bad '#' escape at offset %ld\n", (long)(p - msg));
        out[n++] = '#';
    }
    out[n] = 0;
    printf("%s\n", out);
}

static void logger(fmi2ComponentEnvironment env, fmi2String name, fmi2Status status, fmi2String category,
                   fmi2String message, ...) {
    char buf[8192];
    va_list ap;
    (void)env; (void)name;
    va_start(ap, message);
    vsnprintf(buf, sizeof buf, message ? message : "", ap);   /* the message is a printf format */
    va_end(ap);
    printf("LOG %d %s ", (int)status, category && *category ? category : "-");
    emit_message(buf);
    fflush(stdout);
}

typedef struct {
    fmi2InstantiateTYPE *instantiate; fmi2SetupExperimentTYPE *setup;
    fmi2EnterInitializationModeTYPE *enter; fmi2ExitInitializationModeTYPE *exit_;
    fmi2DoStepTYPE *doStep; fmi2TerminateTYPE *terminate; fmi2FreeInstanceTYPE *freeInstance;
    fmi2ResetTYPE *reset;
    fmi2SetRealTYPE *setReal; fmi2SetIntegerTYPE *setInteger; fmi2SetBooleanTYPE *setBoolean;
    fmi2GetRealTYPE *getReal; fmi2GetIntegerTYPE *getInteger; fmi2GetBooleanTYPE *getBoolean;
    fmi2DeSerializeFMUstateTYPE *deserialize; fmi2SetFMUstateTYPE *setState; fmi2FreeFMUstateTYPE *freeState;
} Api;

static int call(const char *what, fmi2Status s) { printf("CALL %s %d\n", what, (int)s); fflush(stdout); return (int)s; }

static int do_set(Api *a, fmi2Component c, const char *spec, const char *when) {
    char t; unsigned vr; char val[64]; char label[96];
    if (sscanf(spec, "%c:%u=%63s", &t, &vr, val) != 3) { printf("BAD OPTION %s\n", spec); exit(2); }
    fmi2ValueReference v = vr;
    snprintf(label, sizeof label, "fmi2Set%s(%s)", t == 'r' ? "Real" : t == 'i' ? "Integer" : "Boolean", when);
    if (t == 'r') { fmi2Real x = strtod(val, NULL); return call(label, a->setReal(c, &v, 1, &x)); }
    if (t == 'i') { fmi2Integer x = (fmi2Integer)strtol(val, NULL, 10); return call(label, a->setInteger(c, &v, 1, &x)); }
    fmi2Boolean x = (fmi2Boolean)(strcmp(val, "1") == 0 || strcmp(val, "true") == 0);
    return call(label, a->setBoolean(c, &v, 1, &x));
}

static void do_get(Api *a, fmi2Component c, const char *spec) {
    char t; unsigned vr;
    if (sscanf(spec, "%c:%u", &t, &vr) != 2) { printf("BAD OPTION %s\n", spec); exit(2); }
    fmi2ValueReference v = vr;
    if (t == 'r') { fmi2Real x = 0; if (!call("fmi2GetReal", a->getReal(c, &v, 1, &x))) printf("GET r %u %.17g\n", vr, x); }
    else if (t == 'i') { fmi2Integer x = 0; if (!call("fmi2GetInteger", a->getInteger(c, &v, 1, &x))) printf("GET i %u %d\n", vr, x); }
    else { fmi2Boolean x = 0; if (!call("fmi2GetBoolean", a->getBoolean(c, &v, 1, &x))) printf("GET b %u %d\n", vr, x); }
}

#define LOAD(field, name) do { a.field = dlsym(lib, name); if (!a.field) { printf("MISSING %s\n", name); return 3; } } while (0)

int main(int argc, char **argv) {
    if (argc < 7) { fprintf(stderr, "usage: fmi2host LIB GUID RESOURCE_URI START STOP STEP [options]\n"); return 2; }
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { printf("DLOPEN FAILED: %s\n", dlerror()); return 1; }
    Api a;
    LOAD(instantiate, "fmi2Instantiate"); LOAD(setup, "fmi2SetupExperiment");
    LOAD(enter, "fmi2EnterInitializationMode"); LOAD(exit_, "fmi2ExitInitializationMode");
    LOAD(doStep, "fmi2DoStep"); LOAD(terminate, "fmi2Terminate"); LOAD(freeInstance, "fmi2FreeInstance");
    LOAD(reset, "fmi2Reset"); LOAD(setReal, "fmi2SetReal"); LOAD(setInteger, "fmi2SetInteger");
    LOAD(setBoolean, "fmi2SetBoolean"); LOAD(getReal, "fmi2GetReal"); LOAD(getInteger, "fmi2GetInteger");
    LOAD(getBoolean, "fmi2GetBoolean"); LOAD(deserialize, "fmi2DeSerializeFMUstate");
    LOAD(setState, "fmi2SetFMUstate"); LOAD(freeState, "fmi2FreeFMUstate");
    double start = atof(argv[4]), stop = atof(argv[5]), h = atof(argv[6]), first = -1.0;
    int step_before_init = 0, terminate_twice = 0, garbage = 0, reset = 0, setup_stop = 1;
    for (int i = 7; i < argc; i++) {
        if (!strcmp(argv[i], "--step-before-init")) step_before_init = 1;
        else if (!strcmp(argv[i], "--terminate-twice")) terminate_twice = 1;
        else if (!strcmp(argv[i], "--garbage-state")) garbage = 1;
        else if (!strcmp(argv[i], "--reset")) reset = 1;
        else if (!strcmp(argv[i], "--no-setup-stop")) setup_stop = 0;
        else if (!strcmp(argv[i], "--first-step") && i + 1 < argc) first = atof(argv[++i]);
        else if ((!strcmp(argv[i], "--set-init") || !strcmp(argv[i], "--set-step") || !strcmp(argv[i], "--get"))
                 && i + 1 < argc) i++;
        else { printf("BAD OPTION %s\n", argv[i]); return 2; }
    }
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = a.instantiate("host", fmi2CoSimulation, argv[2], argv[3], &cb, fmi2False, fmi2True);
    if (!c) { printf("INSTANTIATE FAILED\n"); return 5; }
    for (int round = 0; round < 1 + reset; round++) {
        if (round > 0) call("fmi2Reset", a.reset(c));
        if (step_before_init && round == 0) call("fmi2DoStep(before init)", a.doStep(c, start, h, fmi2True));
        call("fmi2SetupExperiment", a.setup(c, fmi2False, 0.0, start, setup_stop ? fmi2True : fmi2False, stop));
        call("fmi2EnterInitializationMode", a.enter(c));
        for (int i = 7; i < argc && round == 0; i++)
            if (!strcmp(argv[i], "--set-init")) do_set(&a, c, argv[++i], "init");
        int ok = call("fmi2ExitInitializationMode", a.exit_(c)) <= fmi2Warning;
        for (int i = 7; i < argc && round == 0; i++)
            if (!strcmp(argv[i], "--set-step")) do_set(&a, c, argv[++i], "step");
        if (garbage && round == 0) {
            const char junk[] = "\x01\x02 not a state {";
            fmi2FMUstate st = NULL;
            if (call("fmi2DeSerializeFMUstate", a.deserialize(c, (const fmi2Byte *)junk, sizeof junk, &st)) <= fmi2Warning) {
                call("fmi2SetFMUstate", a.setState(c, st));
                call("fmi2FreeFMUstate", a.freeState(c, &st));
            }
        }
        /* doStep to the stop time on an integer counter; stop at the first status worse than warning */
        long n = (long)((stop - start) / h + 0.5), k = 0, steps = 0;
        double t = start;
        if (ok && first > 0) {
            int s = call("fmi2DoStep(first)", a.doStep(c, t, first, fmi2True));
            if (s <= fmi2Warning) { t += first; k = -1; steps = 1; }
        }
        for (; k >= 0 && k < n; k++) {
            t = start + k * h;
            fmi2Status s = a.doStep(c, t, h, fmi2True);
            steps++;
            if (s > fmi2Warning) { call("fmi2DoStep", s); break; }
        }
        printf("STEPS %ld\n", steps);
        for (int i = 7; i < argc; i++)
            if (!strcmp(argv[i], "--get")) do_get(&a, c, argv[++i]);
        call("fmi2Terminate", a.terminate(c));
        if (terminate_twice) call("fmi2Terminate(again)", a.terminate(c));
    }
    a.freeInstance(c);
    printf("CALL fmi2FreeInstance 0\nDONE\n");
    fflush(stdout);
    return 0;
}
