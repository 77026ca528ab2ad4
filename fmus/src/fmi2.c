/* FMI 2.0 Co-Simulation glue for the quadcopter model (model.c).
 *
 * Every FMI 2 function is exported; the ones this FMU does not support (Model Exchange,
 * directional derivatives, input interpolation, asynchronous steps) log and return fmi2Error.
 * All mutable state lives in the Instance struct: any number of instances per process.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "guid.h"
#include "model.h"

/* Value references, one per line "#define VR_<name> <vr>": tests/test_fmus checks these
 * against modelDescription.xml. */
#define VR_x 0
#define VR_y 1
#define VR_z 2
#define VR_vx 3
#define VR_vy 4
#define VR_vz 5
#define VR_phi 6
#define VR_theta 7
#define VR_psi 8
#define VR_p 9
#define VR_q 10
#define VR_r 11
#define VR_U1 12
#define VR_U2 13
#define VR_U3 14
#define VR_U4 15
#define VR_m 16
#define VR_g 17
#define VR_Jxx 18
#define VR_Jyy 19
#define VR_Jzz 20
#define VR_l 21
#define VR_d 22
#define VR_x0 23
#define VR_y0 24
#define VR_z0 25
#define VR_vx0 26
#define VR_vy0 27
#define VR_vz0 28
#define VR_phi0 29
#define VR_theta0 30
#define VR_psi0 31
#define VR_p0 32
#define VR_q0 33
#define VR_r0 34
#define VR_COUNT 35

#if defined(__GNUC__)
#define QC_PRINTF(a, b) __attribute__((format(printf, a, b)))
#else
#define QC_PRINTF(a, b)
#endif

typedef enum {
    PHASE_INSTANTIATED = 0,
    PHASE_INIT,
    PHASE_STEP,
    PHASE_TERMINATED,
    PHASE_ERROR
} Phase;

/* Everything fmi2GetFMUstate saves. */
typedef struct {
    int phase;
    double time;
    QcParams par;
    double x0[QC_NX];
    double x[QC_NX];
    double u[QC_NU];
} Snapshot;

typedef struct {
    char *name;
    fmi2CallbackFunctions cb;
    fmi2Boolean logging_on;
    Snapshot s;
} Instance;

static const char SERIAL_MAGIC[8] = {'Q', 'C', 'O', 'P', 'T', 'E', 'R', '1'};

static const char *const STATE_NAMES[QC_NX] = {"x",   "y",     "z",   "vx", "vy", "vz",
                                               "phi", "theta", "psi", "p",  "q",  "r"};
static const char *const PHASE_NAMES[] = {"instantiated", "initialization", "step",
                                          "terminated", "error"};

/* ---------------------------------------------------------------- helpers */

static void log_msg(const Instance *c, fmi2Status status, const char *fmt, ...) QC_PRINTF(3, 4);

static void log_msg(const Instance *c, fmi2Status status, const char *fmt, ...) {
    char buf[512];
    va_list ap;
    char *s;
    if (!c || !c->cb.logger) return;
    if (status == fmi2OK && !c->logging_on) return;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    /* The logger takes a printf format: keep the formatted text free of conversions. */
    for (s = buf; *s; ++s) {
        if (*s == '%') *s = ' ';
    }
    c->cb.logger(c->cb.componentEnvironment, c->name, status,
                 status == fmi2OK ? "logAll" : "logStatusError", buf);
}

static void *mem_alloc(const fmi2CallbackFunctions *cb, size_t size) {
    if (cb && cb->allocateMemory) return cb->allocateMemory(1, size);
    return calloc(1, size);
}

static void mem_free(const fmi2CallbackFunctions *cb, void *p) {
    if (!p) return;
    if (cb && cb->freeMemory) {
        cb->freeMemory(p);
    } else {
        free(p);
    }
}

static void snapshot_defaults(Snapshot *s) {
    memset(s, 0, sizeof *s);
    s->phase = PHASE_INSTANTIATED;
    qc_params_default(&s->par);
}

static double *param_slot(QcParams *par, fmi2ValueReference vr) {
    switch (vr) {
        case VR_m: return &par->m;
        case VR_g: return &par->g;
        case VR_Jxx: return &par->Jxx;
        case VR_Jyy: return &par->Jyy;
        case VR_Jzz: return &par->Jzz;
        case VR_l: return &par->l;
        case VR_d: return &par->d;
        default: return 0;
    }
}

static double *slot(Instance *c, fmi2ValueReference vr) {
    if (vr < VR_U1) return &c->s.x[vr - VR_x];
    if (vr < VR_m) return &c->s.u[vr - VR_U1];
    if (vr < VR_x0) return param_slot(&c->s.par, vr);
    if (vr < VR_COUNT) return &c->s.x0[vr - VR_x0];
    return 0;
}

static const char *phase_name(int phase) {
    return (phase >= 0 && phase <= PHASE_ERROR) ? PHASE_NAMES[phase] : "unknown";
}

/* Report a failure: log it, enter the error phase, return fmi2Error. */
static fmi2Status fail(Instance *c, const char *fmt, ...) QC_PRINTF(2, 3);

static fmi2Status fail(Instance *c, const char *fmt, ...) {
    char buf[400];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    log_msg(c, fmi2Error, "%s", buf);
    c->s.phase = PHASE_ERROR;
    return fmi2Error;
}

/* Refuse a call without entering the error phase (wrong phase, unsupported feature). */
static fmi2Status refuse(const Instance *c, const char *what) {
    log_msg(c, fmi2Error, "%s: not allowed in the %s phase or not supported by this FMU", what,
            c ? phase_name(c->s.phase) : "?");
    return fmi2Error;
}

/* ------------------------------------------------ inquire, logging, lifecycle */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component comp, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    if (!c) return fmi2Error;
    for (i = 0; i < nCategories; ++i) {
        if (!categories || !categories[i] ||
            (strcmp(categories[i], "logAll") != 0 &&
             strcmp(categories[i], "logStatusError") != 0)) {
            log_msg(c, fmi2Error, "fmi2SetDebugLogging: unknown log category");
            return fmi2Error;
        }
    }
    c->logging_on = loggingOn;
    return fmi2OK;
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn) {
    Instance probe;
    Instance *c;
    size_t n;
    (void)fmuResourceLocation;
    (void)visible;
    if (!functions || !functions->logger) return 0;
    memset(&probe, 0, sizeof probe);
    probe.cb = *functions;
    probe.name = (char *)(instanceName ? instanceName : "?");
    if (!instanceName || !*instanceName) {
        log_msg(&probe, fmi2Error, "fmi2Instantiate: missing instance name");
        return 0;
    }
    if (fmuType != fmi2CoSimulation) {
        log_msg(&probe, fmi2Error, "fmi2Instantiate: this FMU supports Co-Simulation only");
        return 0;
    }
    if (!fmuGUID || strcmp(fmuGUID, QUADCOPTER_GUID) != 0) {
        log_msg(&probe, fmi2Error, "fmi2Instantiate: GUID mismatch: binary has %s, caller gave %s",
                QUADCOPTER_GUID, fmuGUID ? fmuGUID : "(null)");
        return 0;
    }
    c = (Instance *)mem_alloc(functions, sizeof *c);
    n = strlen(instanceName) + 1;
    if (c) c->name = (char *)mem_alloc(functions, n);
    if (!c || !c->name) {
        if (c) mem_free(functions, c);
        log_msg(&probe, fmi2Error, "fmi2Instantiate: out of memory");
        return 0;
    }
    memcpy(c->name, instanceName, n);
    c->cb = *functions;
    c->logging_on = loggingOn;
    snapshot_defaults(&c->s);
    return (fmi2Component)c;
}

void fmi2FreeInstance(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    fmi2CallbackFunctions cb;
    if (!c) return;
    cb = c->cb;
    mem_free(&cb, c->name);
    mem_free(&cb, c);
}

fmi2Status fmi2SetupExperiment(fmi2Component comp, fmi2Boolean toleranceDefined,
                               fmi2Real tolerance, fmi2Real startTime,
                               fmi2Boolean stopTimeDefined, fmi2Real stopTime) {
    Instance *c = (Instance *)comp;
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!c) return fmi2Error;
    if (c->s.phase != PHASE_INSTANTIATED) return refuse(c, "fmi2SetupExperiment");
    if (!isfinite(startTime)) return fail(c, "fmi2SetupExperiment: start time is not finite");
    c->s.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (c->s.phase != PHASE_INSTANTIATED) return refuse(c, "fmi2EnterInitializationMode");
    c->s.phase = PHASE_INIT;
    return fmi2OK;
}

fmi2Status fmi2ExitInitializationMode(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    const char *msg;
    int bad;
    if (!c) return fmi2Error;
    if (c->s.phase != PHASE_INIT) return refuse(c, "fmi2ExitInitializationMode");
    msg = qc_params_check(&c->s.par);
    if (msg) return fail(c, "fmi2ExitInitializationMode: parameter %s", msg);
    bad = qc_state_bad_index(c->s.x0);
    if (bad >= 0) {
        return fail(c, "fmi2ExitInitializationMode: initial state %s0 = %g is not finite or "
                       "beyond %g", STATE_NAMES[bad], c->s.x0[bad], QC_STATE_LIMIT);
    }
    memcpy(c->s.x, c->s.x0, sizeof c->s.x);
    c->s.phase = PHASE_STEP;
    return fmi2OK;
}

fmi2Status fmi2Terminate(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (c->s.phase != PHASE_STEP) return refuse(c, "fmi2Terminate");
    c->s.phase = PHASE_TERMINATED;
    return fmi2OK;
}

fmi2Status fmi2Reset(fmi2Component comp) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    snapshot_defaults(&c->s);
    return fmi2OK;
}

/* ------------------------------------------------------- getting and setting */

fmi2Status fmi2GetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    double *p;
    if (!c) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return refuse(c, "fmi2GetReal with NULL arrays");
    for (i = 0; i < nvr; ++i) {
        p = slot(c, vr[i]);
        if (!p) {
            log_msg(c, fmi2Error, "fmi2GetReal: unknown value reference %u", (unsigned)vr[i]);
            return fmi2Error;
        }
        value[i] = *p;
    }
    return fmi2OK;
}

fmi2Status fmi2SetReal(fmi2Component comp, const fmi2ValueReference vr[], size_t nvr,
                       const fmi2Real value[]) {
    Instance *c = (Instance *)comp;
    size_t i;
    fmi2ValueReference r;
    int before_step;
    if (!c) return fmi2Error;
    if (nvr > 0 && (!vr || !value)) return refuse(c, "fmi2SetReal with NULL arrays");
    before_step = c->s.phase == PHASE_INSTANTIATED || c->s.phase == PHASE_INIT;
    if (!before_step && c->s.phase != PHASE_STEP) return refuse(c, "fmi2SetReal");
    for (i = 0; i < nvr; ++i) {
        r = vr[i];
        if (r >= VR_COUNT) {
            log_msg(c, fmi2Error, "fmi2SetReal: unknown value reference %u", (unsigned)r);
            return fmi2Error;
        }
        if (r < VR_U1) {
            log_msg(c, fmi2Error, "fmi2SetReal: %s is an output (set %s0 instead)",
                    STATE_NAMES[r], STATE_NAMES[r]);
            return fmi2Error;
        }
        if (r >= VR_x0) {
            if (!before_step) {
                log_msg(c, fmi2Error, "fmi2SetReal: %s0 is fixed after initialization",
                        STATE_NAMES[r - VR_x0]);
                return fmi2Error;
            }
            c->s.x0[r - VR_x0] = value[i];
            c->s.x[r - VR_x0] = value[i]; /* outputs are calculated from the start state */
        } else {
            *slot(c, r) = value[i];
        }
    }
    return fmi2OK;
}

static fmi2Status no_variables(Instance *c, const char *what, size_t nvr) {
    if (!c) return fmi2Error;
    if (nvr == 0) return fmi2OK;
    log_msg(c, fmi2Error, "%s: this FMU has no variables of that type", what);
    return fmi2Error;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return no_variables((Instance *)c, "fmi2GetInteger", nvr);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return no_variables((Instance *)c, "fmi2GetBoolean", nvr);
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         fmi2String value[]) {
    (void)vr;
    (void)value;
    return no_variables((Instance *)c, "fmi2GetString", nvr);
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Integer value[]) {
    (void)vr;
    (void)value;
    return no_variables((Instance *)c, "fmi2SetInteger", nvr);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                          const fmi2Boolean value[]) {
    (void)vr;
    (void)value;
    return no_variables((Instance *)c, "fmi2SetBoolean", nvr);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                         const fmi2String value[]) {
    (void)vr;
    (void)value;
    return no_variables((Instance *)c, "fmi2SetString", nvr);
}

/* ------------------------------------------------------------- FMU state */

fmi2Status fmi2GetFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = (Instance *)comp;
    Snapshot *s;
    if (!c) return fmi2Error;
    if (!FMUstate) return refuse(c, "fmi2GetFMUstate with NULL pointer");
    s = (Snapshot *)*FMUstate;
    if (!s) s = (Snapshot *)mem_alloc(&c->cb, sizeof *s);
    if (!s) return fail(c, "fmi2GetFMUstate: out of memory");
    *s = c->s;
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2SetFMUstate(fmi2Component comp, fmi2FMUstate FMUstate) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (!FMUstate) return refuse(c, "fmi2SetFMUstate with NULL state");
    c->s = *(const Snapshot *)FMUstate;
    return fmi2OK;
}

fmi2Status fmi2FreeFMUstate(fmi2Component comp, fmi2FMUstate *FMUstate) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (!FMUstate) return fmi2OK;
    mem_free(&c->cb, *FMUstate);
    *FMUstate = 0;
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component comp, fmi2FMUstate FMUstate, size_t *size) {
    (void)FMUstate;
    if (!comp || !size) return fmi2Error;
    *size = sizeof SERIAL_MAGIC + sizeof(Snapshot);
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component comp, fmi2FMUstate FMUstate,
                                 fmi2Byte serializedState[], size_t size) {
    Instance *c = (Instance *)comp;
    if (!c) return fmi2Error;
    if (!FMUstate || !serializedState || size < sizeof SERIAL_MAGIC + sizeof(Snapshot)) {
        return refuse(c, "fmi2SerializeFMUstate with a NULL state or a short buffer");
    }
    memcpy(serializedState, SERIAL_MAGIC, sizeof SERIAL_MAGIC);
    memcpy(serializedState + sizeof SERIAL_MAGIC, FMUstate, sizeof(Snapshot));
    return fmi2OK;
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component comp, const fmi2Byte serializedState[],
                                   size_t size, fmi2FMUstate *FMUstate) {
    Instance *c = (Instance *)comp;
    Snapshot *s;
    if (!c) return fmi2Error;
    if (!FMUstate || !serializedState || size != sizeof SERIAL_MAGIC + sizeof(Snapshot) ||
        memcmp(serializedState, SERIAL_MAGIC, sizeof SERIAL_MAGIC) != 0) {
        return refuse(c, "fmi2DeSerializeFMUstate with data not made by this FMU");
    }
    s = (Snapshot *)*FMUstate;
    if (!s) s = (Snapshot *)mem_alloc(&c->cb, sizeof *s);
    if (!s) return fail(c, "fmi2DeSerializeFMUstate: out of memory");
    memcpy(s, serializedState + sizeof SERIAL_MAGIC, sizeof *s);
    *FMUstate = s;
    return fmi2OK;
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[],
                                        fmi2Real dvUnknown[]) {
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    return refuse((Instance *)c, "fmi2GetDirectionalDerivative");
}

/* ------------------------------------------------ Model Exchange (unsupported) */

fmi2Status fmi2EnterEventMode(fmi2Component c) {
    return refuse((Instance *)c, "fmi2EnterEventMode");
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *fmi2eventInfo) {
    (void)fmi2eventInfo;
    return refuse((Instance *)c, "fmi2NewDiscreteStates");
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) {
    return refuse((Instance *)c, "fmi2EnterContinuousTimeMode");
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode,
                                       fmi2Boolean *terminateSimulation) {
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)enterEventMode;
    (void)terminateSimulation;
    return refuse((Instance *)c, "fmi2CompletedIntegratorStep");
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time) {
    (void)time;
    return refuse((Instance *)c, "fmi2SetTime");
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx) {
    (void)x;
    (void)nx;
    return refuse((Instance *)c, "fmi2SetContinuousStates");
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx) {
    (void)derivatives;
    (void)nx;
    return refuse((Instance *)c, "fmi2GetDerivatives");
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni) {
    (void)eventIndicators;
    (void)ni;
    return refuse((Instance *)c, "fmi2GetEventIndicators");
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx) {
    (void)x;
    (void)nx;
    return refuse((Instance *)c, "fmi2GetContinuousStates");
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx) {
    (void)x_nominal;
    (void)nx;
    return refuse((Instance *)c, "fmi2GetNominalsOfContinuousStates");
}

/* ------------------------------------------------------------ Co-Simulation */

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                       size_t nvr, const fmi2Integer order[],
                                       const fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return refuse((Instance *)c, "fmi2SetRealInputDerivatives");
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[],
                                        size_t nvr, const fmi2Integer order[],
                                        fmi2Real value[]) {
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    return refuse((Instance *)c, "fmi2GetRealOutputDerivatives");
}

fmi2Status fmi2DoStep(fmi2Component comp, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentPoint) {
    Instance *c = (Instance *)comp;
    const double t = currentCommunicationPoint, h = communicationStepSize;
    const char *msg;
    int k, bad;
    (void)noSetFMUStatePriorToCurrentPoint;
    if (!c) return fmi2Error;
    if (c->s.phase != PHASE_STEP) return refuse(c, "fmi2DoStep");
    if (!isfinite(t) || !isfinite(h) || h < 0.0) {
        return fail(c, "fmi2DoStep at t = %.9g s: bad step size h = %g s", t, h);
    }
    for (k = 0; k < QC_NU; ++k) {
        if (!isfinite(c->s.u[k])) {
            return fail(c, "fmi2DoStep at t = %.9g s: input U%d = %g is not finite", t, k + 1,
                        c->s.u[k]);
        }
    }
    msg = qc_params_check(&c->s.par);
    if (msg) return fail(c, "fmi2DoStep at t = %.9g s: parameter %s", t, msg);
    bad = qc_advance(&c->s.par, c->s.x, c->s.u, h);
    if (bad >= 0) {
        return fail(c, "fmi2DoStep at t = %.9g s, h = %g s: state %s = %g blew up "
                       "(not finite or beyond %g); inputs U = [%g, %g, %g, %g]",
                    t, h, STATE_NAMES[bad], c->s.x[bad], QC_STATE_LIMIT, c->s.u[0], c->s.u[1],
                    c->s.u[2], c->s.u[3]);
    }
    c->s.time = t + h;
    return fmi2OK;
}

fmi2Status fmi2CancelStep(fmi2Component c) { return refuse((Instance *)c, "fmi2CancelStep"); }

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value) {
    (void)s;
    (void)value;
    return refuse((Instance *)c, "fmi2GetStatus");
}

fmi2Status fmi2GetRealStatus(fmi2Component comp, const fmi2StatusKind s, fmi2Real *value) {
    Instance *c = (Instance *)comp;
    if (!c || !value) return fmi2Error;
    if (s != fmi2LastSuccessfulTime) return refuse(c, "fmi2GetRealStatus of that kind");
    *value = c->s.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value) {
    (void)s;
    (void)value;
    return refuse((Instance *)c, "fmi2GetIntegerStatus");
}

fmi2Status fmi2GetBooleanStatus(fmi2Component comp, const fmi2StatusKind s,
                                fmi2Boolean *value) {
    Instance *c = (Instance *)comp;
    if (!c || !value) return fmi2Error;
    if (s != fmi2Terminated) return refuse(c, "fmi2GetBooleanStatus of that kind");
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value) {
    (void)s;
    (void)value;
    return refuse((Instance *)c, "fmi2GetStringStatus");
}
