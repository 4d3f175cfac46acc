/* FMI 2.0.4 co-simulation interface of the corpus template (included by cfmu.h only). */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }
const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t n, const fmi2String categories[]) {
    Inst *m = (Inst *)c;
    size_t k;
    if (!m) return fmi2Error;
    for (k = 0; k < n; k++) {
        if (!categories || !categories[k] || (strcmp(categories[k], "logEvents") && strcmp(categories[k], "logStatusError")
                                              && strcmp(categories[k], "logStatusDiscard"))) {
            logmsg(m, ST_ERROR, "fmi2SetDebugLogging: unknown log category (see LogCategories)");
            return fmi2Error;
        }
    }
    m->loggingOn = loggingOn ? 1 : 0;
    if (n) {
        m->logEvents = 0;
        for (k = 0; k < n; k++)
            if (!strcmp(categories[k], "logEvents")) m->logEvents = 1;
    } else {
        m->logEvents = 1;
    }
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String name, fmi2Type type, fmi2String guid, fmi2String resources,
                              const fmi2CallbackFunctions *cb, fmi2Boolean visible, fmi2Boolean loggingOn) {
    Inst *m;
    (void)resources;
    (void)visible;
    if (!cb || !cb->logger) return NULL;
    if (type != fmi2CoSimulation) {
        cb->logger(cb->componentEnvironment, name ? name : "?", fmi2Error, "logStatusError",
                   "fmi2Instantiate: this FMU supports co-simulation only");
        return NULL;
    }
    m = new_inst(name, guid, loggingOn);
    if (!m) {
        cb->logger(cb->componentEnvironment, name ? name : "?", fmi2Error, "logStatusError",
                   "fmi2Instantiate: NULL name, or a GUID that is not this FMU's");
        return NULL;
    }
    m->cb = cb;
    return m;
}

void fmi2FreeInstance(fmi2Component c) { free_inst((Inst *)c); }

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean tolDefined, fmi2Real tol, fmi2Real start,
                               fmi2Boolean stopDefined, fmi2Real stop) {
    Inst *m = (Inst *)c;
    (void)tolDefined;
    (void)tol;
    if (!m) return fmi2Error;
    if (m->c.state != S_INSTANTIATED) return (fmi2Status)bad_state(m, "fmi2SetupExperiment");
    if (!isfinite(start) || (stopDefined && !(stop >= start))) {
        logmsg(m, ST_ERROR, "fmi2SetupExperiment: startTime %.17g and stopTime %.17g are not an interval", start, stop);
        return fmi2Error;
    }
    m->c.startTime = m->c.time = start;
    m->c.stopDefined = stopDefined ? 1 : 0;
    m->c.stopTime = stopDefined ? stop : INFINITY;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c) {
    Inst *m = (Inst *)c;
    if (!m) return fmi2Error;
    if (m->c.state != S_INSTANTIATED) return (fmi2Status)bad_state(m, "fmi2EnterInitializationMode");
    m->c.state = S_INIT;
    model_calc(m);
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c) {
    Inst *m = (Inst *)c;
    if (!m) return fmi2Error;
    if (m->c.state != S_INIT) return (fmi2Status)bad_state(m, "fmi2ExitInitializationMode");
    model_calc(m);
    m->c.state = S_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component c) {
    Inst *m = (Inst *)c;
    if (!m) return fmi2Error;
    if (m->c.state != S_STEP && m->c.state != S_ERROR) return (fmi2Status)bad_state(m, "fmi2Terminate");
    m->c.state = S_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component c) {
    Inst *m = (Inst *)c;
    if (!m) return fmi2Error;
    set_starts(m);
    model_calc(m);
    return fmi2OK;
}

#define CFMU2_GET(NAME, T, CT, EXPR)                                                                      \
    fmi2Status NAME(fmi2Component instance, const fmi2ValueReference vrs[], size_t nvr, CT values[]) {   \
        size_t nvalues = nvr;                                                                             \
        CFMU_GET(#NAME, T, CT, EXPR)                                                                      \
    }
#define CFMU2_SET(NAME, T, CT, FIELD, CONV)                                                               \
    fmi2Status NAME(fmi2Component instance, const fmi2ValueReference vrs[], size_t nvr, const CT values[]) { \
        size_t nvalues = nvr;                                                                             \
        CFMU_SET(#NAME, T, FIELD, CONV)                                                                   \
    }

CFMU2_GET(fmi2GetReal, T_FLOAT64, fmi2Real, x->f)
CFMU2_GET(fmi2GetInteger, T_INT32, fmi2Integer, x->i)
CFMU2_GET(fmi2GetBoolean, T_BOOL, fmi2Boolean, x->i ? fmi2True : fmi2False)
CFMU2_SET(fmi2SetReal, T_FLOAT64, fmi2Real, f, AS_IS)
CFMU2_SET(fmi2SetInteger, T_INT32, fmi2Integer, i, AS_IS)
CFMU2_SET(fmi2SetBoolean, T_BOOL, fmi2Boolean, i, AS_BOOL)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, fmi2String value[]) {
    Inst *m = (Inst *)c;
    (void)value;
    if (!m) return fmi2Error;
    if (n == 0) return fmi2OK;
    logmsg(m, ST_ERROR, "fmi2GetString: this FMU has no String variable (value reference %u)", vr ? vr[0] : 0u);
    return fmi2Error;
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2String value[]) {
    Inst *m = (Inst *)c;
    (void)value;
    if (!m) return fmi2Error;
    if (n == 0) return fmi2OK;
    logmsg(m, ST_ERROR, "fmi2SetString: this FMU has no String variable (value reference %u)", vr ? vr[0] : 0u);
    return fmi2Error;
}

/* FMU state: a heap copy of Core; serialized as its bytes behind a size check. */
fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *s) {
    Inst *m = (Inst *)c;
    if (!m || !s) return fmi2Error;
    if (!*s) {
        *s = malloc(sizeof(Core));
        if (!*s) { logmsg(m, ST_ERROR, "fmi2GetFMUstate: out of memory"); return fmi2Error; }
    }
    memcpy(*s, &m->c, sizeof(Core));
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate s) {
    Inst *m = (Inst *)c;
    if (!m) return fmi2Error;
    if (!s) { logmsg(m, ST_ERROR, "fmi2SetFMUstate: NULL state"); return fmi2Error; }
    memcpy(&m->c, s, sizeof(Core));
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *s) {
    if (!c || !s) return fmi2Error;
    free(*s);
    *s = NULL;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate s, size_t *size) {
    if (!c || !s || !size) return fmi2Error;
    *size = sizeof(Core);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate s, fmi2Byte bytes[], size_t size) {
    Inst *m = (Inst *)c;
    if (!m || !s || !bytes) return fmi2Error;
    if (size != sizeof(Core)) { logmsg(m, ST_ERROR, "fmi2SerializeFMUstate: size %zu, expected %zu", size, sizeof(Core)); return fmi2Error; }
    memcpy(bytes, s, sizeof(Core));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte bytes[], size_t size, fmi2FMUstate *s) {
    Inst *m = (Inst *)c;
    if (!m || !bytes || !s) return fmi2Error;
    if (size != sizeof(Core)) {
        logmsg(m, ST_ERROR, "fmi2DeSerializeFMUstate: %zu bytes is not a state of this FMU (%zu)", size, sizeof(Core));
        return fmi2Error;
    }
    if (!*s) *s = malloc(sizeof(Core));
    if (!*s) return fmi2Error;
    memcpy(*s, bytes, sizeof(Core));
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference u[], size_t nu,
                                        const fmi2ValueReference z[], size_t nz, const fmi2Real dz[], fmi2Real du[]) {
    Inst *m = (Inst *)c;
    (void)u; (void)nu; (void)z; (void)nz; (void)dz; (void)du;
    if (!m) return fmi2Error;
    logmsg(m, ST_ERROR, "fmi2GetDirectionalDerivative: not provided (providesDirectionalDerivative is false)");
    return fmi2Error;
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    Inst *m = (Inst *)c;
    (void)vr; (void)n; (void)order; (void)value;
    if (!m) return fmi2Error;
    logmsg(m, ST_ERROR, "fmi2SetRealInputDerivatives: not provided (canInterpolateInputs is false)");
    return fmi2Error;
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t n, const fmi2Integer order[],
                                        fmi2Real value[]) {
    Inst *m = (Inst *)c;
    (void)vr; (void)n; (void)order; (void)value;
    if (!m) return fmi2Error;
    logmsg(m, ST_ERROR, "fmi2GetRealOutputDerivatives: not provided (maxOutputDerivativeOrder is 0)");
    return fmi2Error;
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real tc, fmi2Real h, fmi2Boolean noSetPrior) {
    Inst *m = (Inst *)c;
    int r;
    (void)noSetPrior;
    if (!m) return fmi2Error;
    r = step_checks(m, tc, h, "fmi2DoStep");
    if (r != ST_OK) return (fmi2Status)r;
    r = run_step(m, tc, h);
    if (r == STEP_ERROR) return fmi2Error;
    /* FMI 2.0.4 section 4.2.3: a slave that ends the simulation inside the step returns fmi2Discard, and
     * fmi2GetBooleanStatus(fmi2Terminated) is then true; one that reaches the end exactly completes the step. */
    if (r == STEP_TERMINATE && m->c.time < tc + h) {
        logmsg(m, ST_DISCARD, "fmi2DoStep: the model ended the simulation at t = %.17g, inside the step", m->c.time);
        return fmi2Discard;
    }
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) {
    Inst *m = (Inst *)c;
    if (!m) return fmi2Error;
    logmsg(m, ST_ERROR, "fmi2CancelStep: doStep never returns fmi2Pending here (canRunAsynchronuously is false)");
    return fmi2Error;
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    Inst *m = (Inst *)c;
    if (!m || !value) return fmi2Error;
    if (s == fmi2DoStepStatus) {
        *value = m->c.terminated ? fmi2Discard : fmi2OK;
        return fmi2OK;
    }
    logmsg(m, ST_DISCARD, "fmi2GetStatus: status kind %d is not provided", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value) {
    Inst *m = (Inst *)c;
    if (!m || !value) return fmi2Error;
    if (s == fmi2LastSuccessfulTime) {
        *value = m->c.time;
        return fmi2OK;
    }
    logmsg(m, ST_DISCARD, "fmi2GetRealStatus: status kind %d is not provided", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    Inst *m = (Inst *)c;
    (void)value;
    if (!m) return fmi2Error;
    logmsg(m, ST_DISCARD, "fmi2GetIntegerStatus: status kind %d is not provided", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value) {
    Inst *m = (Inst *)c;
    if (!m || !value) return fmi2Error;
    if (s == fmi2Terminated) {
        *value = m->c.terminated ? fmi2True : fmi2False;
        return fmi2OK;
    }
    logmsg(m, ST_DISCARD, "fmi2GetBooleanStatus: status kind %d is not provided", (int)s);
    return fmi2Discard;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    Inst *m = (Inst *)c;
    (void)value;
    if (!m) return fmi2Error;
    logmsg(m, ST_DISCARD, "fmi2GetStringStatus: status kind %d is not provided", (int)s);
    return fmi2Discard;
}
