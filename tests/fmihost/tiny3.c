/* Fmi3Tiny: the smallest FMI 3.0 co-simulation FMU the host layer's tests need.
 *
 * x' = k u (explicit Euler per doStep); one variable of every FMI 3.0 numeric type and Boolean
 * (stored and returned as set), a Float64 array arr[3], FMU state and its serialization.  The
 * parameter "mode" selects a misbehaviour: 1 ends the simulation at t >= 0.5 (fmi3Discard with
 * terminateSimulation), 2 returns fmi3Fatal from doStep, 3 returns early at mid-step, 4 logs an
 * error but returns fmi3OK.  tiny_calls counts every FMI call, so a test can see that nothing is
 * called after fatal.  The other FMI 3.0 functions are stubs (stubs3.c). */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <stdio.h>
#include "fmi3Functions.h"

__attribute__((visibility("default"))) long long tiny_calls = 0;

typedef struct {
    double time, x, u, k;
    int32_t mode;
    float f32; int8_t i8; uint8_t u8; int16_t i16; uint16_t u16; int32_t i32; uint32_t u32;
    int64_t i64; uint64_t u64; bool b;
    double arr[3];
} State;

typedef struct {
    State s;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} Inst;

static void defaults(State *s) {
    memset(s, 0, sizeof *s);
    s->u = 1.0; s->k = 1.0;
    s->arr[0] = 1.0; s->arr[1] = 2.0; s->arr[2] = 3.0;
}

static fmi3Status say(Inst *p, fmi3Status st, const char *msg) {
    if (p->log) p->log(p->env, st, st >= fmi3Error ? "logStatusError" : "logEvents", msg);
    return st;
}

static fmi3Status bad_vr(Inst *p, const char *f, unsigned vr) {
    char buf[128];
    snprintf(buf, sizeof buf, "%s: no variable of this type has value reference %u", f, vr);
    return say(p, fmi3Error, buf);
}

const char *fmi3GetVersion(void) { tiny_calls++; return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance i, fmi3Boolean on, size_t n, const fmi3String c[]) {
    (void)i; (void)on; (void)n; (void)c; tiny_calls++; return fmi3OK;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String name, fmi3String token, fmi3String res, fmi3Boolean visible,
        fmi3Boolean logging, fmi3Boolean eventMode, fmi3Boolean early, const fmi3ValueReference req[], size_t nreq,
        fmi3InstanceEnvironment env, fmi3LogMessageCallback log, fmi3IntermediateUpdateCallback upd) {
    (void)res; (void)visible; (void)logging; (void)eventMode; (void)early; (void)req; (void)nreq; (void)upd;
    tiny_calls++;
    if (strcmp(token, "{f3e1a7c2-0000-4000-8000-000000000003}") != 0 || strcmp(name, "null") == 0) return NULL;
    Inst *p = calloc(1, sizeof *p);
    if (!p) return NULL;
    defaults(&p->s);
    p->env = env; p->log = log;
    say(p, fmi3OK, "instantiated");
    return p;
}

void fmi3FreeInstance(fmi3Instance i) { tiny_calls++; free(i); }

fmi3Status fmi3EnterInitializationMode(fmi3Instance i, fmi3Boolean tolDef, fmi3Float64 tol, fmi3Float64 start,
        fmi3Boolean stopDef, fmi3Float64 stop) {
    (void)tolDef; (void)tol; (void)stopDef; (void)stop; tiny_calls++;
    ((Inst *)i)->s.time = start;
    return fmi3OK;
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance i) { (void)i; tiny_calls++; return fmi3OK; }
fmi3Status fmi3EnterStepMode(fmi3Instance i) { (void)i; tiny_calls++; return fmi3OK; }
fmi3Status fmi3Terminate(fmi3Instance i) { (void)i; tiny_calls++; return fmi3OK; }
fmi3Status fmi3Reset(fmi3Instance i) { tiny_calls++; defaults(&((Inst *)i)->s); return fmi3OK; }

fmi3Status fmi3GetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, fmi3Float64 v[], size_t nv) {
    Inst *p = i; size_t k = 0; tiny_calls++;
    for (size_t j = 0; j < nvr; j++) {
        switch (vr[j]) {
        case 0: if (k < nv) v[k++] = p->s.time; break;
        case 1: if (k < nv) v[k++] = p->s.x; break;
        case 2: if (k < nv) v[k++] = p->s.u; break;
        case 3: if (k < nv) v[k++] = p->s.k; break;
        case 20: for (int a = 0; a < 3 && k < nv; a++) v[k++] = p->s.arr[a]; break;
        default: return bad_vr(p, "fmi3GetFloat64", vr[j]);
        }
    }
    return k == nv ? fmi3OK : say(p, fmi3Error, "fmi3GetFloat64: nValues does not match the variables");
}

fmi3Status fmi3SetFloat64(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, const fmi3Float64 v[],
        size_t nv) {
    Inst *p = i; size_t k = 0; tiny_calls++;
    for (size_t j = 0; j < nvr; j++) {
        switch (vr[j]) {
        case 2: if (k < nv) p->s.u = v[k++]; break;
        case 3: if (k < nv) p->s.k = v[k++]; break;
        case 20: for (int a = 0; a < 3 && k < nv; a++) p->s.arr[a] = v[k++]; break;
        default: return bad_vr(p, "fmi3SetFloat64", vr[j]);
        }
    }
    return k == nv ? fmi3OK : say(p, fmi3Error, "fmi3SetFloat64: nValues does not match the variables");
}

#define SCALAR(NAME, T, VR, FIELD)                                                                         \
fmi3Status fmi3Get##NAME(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, T v[], size_t nv) {    \
    Inst *p = i; tiny_calls++;                                                                             \
    if (nv != nvr) return say(p, fmi3Error, "fmi3Get" #NAME ": nValues != nValueReferences");              \
    for (size_t j = 0; j < nvr; j++) {                                                                     \
        if (vr[j] == VR) v[j] = p->s.FIELD;                                                                \
        else if (VR == 15 && vr[j] == 4) v[j] = (T)p->s.mode;                                              \
        else return bad_vr(p, "fmi3Get" #NAME, vr[j]);                                                     \
    }                                                                                                      \
    return fmi3OK;                                                                                         \
}                                                                                                          \
fmi3Status fmi3Set##NAME(fmi3Instance i, const fmi3ValueReference vr[], size_t nvr, const T v[], size_t nv) { \
    Inst *p = i; tiny_calls++;                                                                             \
    if (nv != nvr) return say(p, fmi3Error, "fmi3Set" #NAME ": nValues != nValueReferences");              \
    for (size_t j = 0; j < nvr; j++) {                                                                     \
        if (vr[j] == VR) p->s.FIELD = v[j];                                                                \
        else if (VR == 15 && vr[j] == 4) p->s.mode = (int32_t)v[j];                                        \
        else return bad_vr(p, "fmi3Set" #NAME, vr[j]);                                                     \
    }                                                                                                      \
    return fmi3OK;                                                                                         \
}

SCALAR(Float32, fmi3Float32, 10, f32)
SCALAR(Int8, fmi3Int8, 11, i8)
SCALAR(UInt8, fmi3UInt8, 12, u8)
SCALAR(Int16, fmi3Int16, 13, i16)
SCALAR(UInt16, fmi3UInt16, 14, u16)
SCALAR(Int32, fmi3Int32, 15, i32)
SCALAR(UInt32, fmi3UInt32, 16, u32)
SCALAR(Int64, fmi3Int64, 17, i64)
SCALAR(UInt64, fmi3UInt64, 18, u64)
SCALAR(Boolean, fmi3Boolean, 19, b)

fmi3Status fmi3DoStep(fmi3Instance i, fmi3Float64 t, fmi3Float64 h, fmi3Boolean noSet, fmi3Boolean *event,
        fmi3Boolean *terminate, fmi3Boolean *early, fmi3Float64 *last) {
    Inst *p = i; (void)noSet; tiny_calls++;
    *event = fmi3False; *terminate = fmi3False; *early = fmi3False; *last = t;
    switch (p->s.mode) {
    case 1:
        if (t >= 0.5 - 1e-12) { *terminate = fmi3True; return say(p, fmi3Discard, "the simulation ends at t = 0.5"); }
        break;
    case 2:
        return say(p, fmi3Fatal, "fatal on purpose");
    case 3:
        p->s.x += p->s.k * p->s.u * h / 2; p->s.time = t + h / 2;
        *early = fmi3True; *last = t + h / 2;
        return fmi3OK;
    case 4:
        say(p, fmi3Error, "an error logged with fmi3OK");
        break;
    }
    p->s.x += p->s.k * p->s.u * h; p->s.time = t + h; *last = t + h;
    return fmi3OK;
}

fmi3Status fmi3GetFMUState(fmi3Instance i, fmi3FMUState *s) {
    tiny_calls++;
    State *c = malloc(sizeof *c);
    if (!c) return fmi3Error;
    *c = ((Inst *)i)->s; *s = c;
    return fmi3OK;
}

fmi3Status fmi3SetFMUState(fmi3Instance i, fmi3FMUState s) { tiny_calls++; ((Inst *)i)->s = *(State *)s; return fmi3OK; }

fmi3Status fmi3FreeFMUState(fmi3Instance i, fmi3FMUState *s) { (void)i; tiny_calls++; free(*s); *s = NULL; return fmi3OK; }

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance i, fmi3FMUState s, size_t *size) {
    (void)i; (void)s; tiny_calls++; *size = sizeof(State); return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance i, fmi3FMUState s, fmi3Byte buf[], size_t size) {
    (void)i; tiny_calls++;
    if (size != sizeof(State)) return fmi3Error;
    memcpy(buf, s, sizeof(State));
    return fmi3OK;
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance i, const fmi3Byte buf[], size_t size, fmi3FMUState *s) {
    tiny_calls++;
    if (size != sizeof(State)) return say(i, fmi3Error, "fmi3DeserializeFMUState: wrong size");
    State *c = malloc(sizeof *c);
    if (!c) return fmi3Error;
    memcpy(c, buf, sizeof *c); *s = c;
    return fmi3OK;
}
