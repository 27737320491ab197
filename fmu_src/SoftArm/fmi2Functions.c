/*
 * fmi2Functions.c - FMI 2.0 interface of the SoftArm FMU (Model Exchange and
 * Co-Simulation in one binary).  A thin adapter over the generic glue
 * (fmu_instance.h): the
 * call-sequence checks, argument checks and the mapping of FMI 2.0 scalar
 * value references (element k of an array variable has VR base + k).
 *
 * Log categories: logEvents, logStatusWarning, logStatusError.  Errors are
 * logged even with loggingOn = false (unless switched off with
 * fmi2SetDebugLogging); every fmi2Error return moves the instance to the
 * Error state, left only by fmi2Reset or a successful fmi2SetFMUstate.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_log.h"
#include "fmu_instance.h"

#define FMI2_MAGIC 0x32414153u /* "SAA2" */

typedef struct {
    uint32_t magic;
    sa_instance in;
    fmi2CallbackLogger logger;
    fmi2CallbackFreeMemory free_memory;
    fmi2CallbackAllocateMemory allocate_memory;
    fmi2ComponentEnvironment env;
} fmi2_inst;

/* The FMI 2.0 logger treats the message as a printf format: fmi2_log.h escapes '%'. */
static void emit2(void *host, sa_status st, const char *category, const char *message)
{
    fmi2_inst *c = (fmi2_inst *)host;
    fmi2_log_escaped(c->logger, c->env, c->in.name, (fmi2Status)st, category, message);
}

static sa_instance *get_inst(fmi2Component c)
{
    fmi2_inst *w = (fmi2_inst *)c;
    if (!w || w->magic != FMI2_MAGIC)
        return NULL;
    return &w->in;
}

/* Instance and call-sequence check at the top of every function (the
 * modes it may be called in: MASK_<name>, fmu_modes.h). */
#define BEGIN(fname)                               \
    static const char fn[] = #fname;               \
    sa_instance *in = get_inst(c);                 \
    if (!in)                                       \
        return fmi2Error;                          \
    if (!sa_allowed(in, MASK_##fname, fn))         \
        return fmi2Error

#define REQUIRE(iface)                             \
    if (!sa_require_interface(in, (iface), fn))    \
        return fmi2Error

#define NONNULL(ptr, label)                                                 \
    if (!(ptr))                                                             \
        return (fmi2Status)sa_fail(in, "%s: argument %s = NULL", fn, label)

/* ------------------------------------------------------------------------ */

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    BEGIN(fmi2SetDebugLogging);
    return (fmi2Status)sa_set_debug_logging(in, fn, loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation,
                              const fmi2CallbackFunctions *functions, fmi2Boolean visible,
                              fmi2Boolean loggingOn)
{
    fmi2_inst *w;
    sa_config cfg;
    (void)fmuGUID; (void)fmuResourceLocation; (void)visible;
    if (!functions)
        return NULL;
    if (!instanceName || !*instanceName) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, "?", fmi2Error, SA_LOG_ERROR,
                              "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2ModelExchange && fmuType != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, SA_LOG_ERROR,
                              "fmi2Instantiate: fmuType must be fmi2ModelExchange or fmi2CoSimulation");
        return NULL;
    }
    if (functions->allocateMemory && functions->freeMemory)
        w = (fmi2_inst *)functions->allocateMemory(1, sizeof *w);
    else
        w = (fmi2_inst *)calloc(1, sizeof *w);
    if (!w) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, SA_LOG_ERROR,
                              "fmi2Instantiate: out of memory");
        return NULL;
    }
    memset(w, 0, sizeof *w);
    w->magic = FMI2_MAGIC;
    w->logger = functions->logger;
    if (functions->allocateMemory && functions->freeMemory) {
        w->allocate_memory = functions->allocateMemory;
        w->free_memory = functions->freeMemory;
    }
    w->env = functions->componentEnvironment;
    cfg.fmi_version = 2;
    cfg.type = fmuType == fmi2ModelExchange ? SA_MODEL_EXCHANGE : SA_CO_SIMULATION;
    cfg.event_mode_used = 0;
    sa_instance_init(&w->in, &cfg, instanceName, loggingOn, emit2, w);
    sa_log_event(&w->in, "fmi2Instantiate: %s instance \"%s\"",
                 fmuType == fmi2ModelExchange ? "Model Exchange" : "Co-Simulation", w->in.name);
    return w;
}

static void *alloc2(void *ctx, size_t size)
{
    fmi2_inst *w = (fmi2_inst *)ctx;
    void *p = w->allocate_memory ? w->allocate_memory(1, size) : calloc(1, size);
    if (p)
        memset(p, 0, size);
    return p;
}

static void free2(void *ctx, void *p)
{
    fmi2_inst *w = (fmi2_inst *)ctx;
    if (w->free_memory)
        w->free_memory(p);
    else
        free(p);
}

void fmi2FreeInstance(fmi2Component c)
{
    fmi2_inst *w = (fmi2_inst *)c;
    if (!get_inst(c))
        return;
    w->magic = 0;
    free2(w, w);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN(fmi2SetupExperiment);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    if (!isfinite(startTime))
        return (fmi2Status)sa_fail(in, "%s: startTime must be finite", fn);
    in->s.time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN(fmi2EnterInitializationMode);
    return (fmi2Status)sa_enter_init(in, fn, in->s.time);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN(fmi2ExitInitializationMode);
    return (fmi2Status)sa_exit_init(in, fn);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN(fmi2Terminate);
    return (fmi2Status)sa_terminate(in);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN(fmi2Reset);
    sa_instance_reset(in);
    sa_log_event(in, "%s: back to Instantiated with start values", fn);
    return fmi2OK;
}

/* ---- values -------------------------------------------------------------- */

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
{
    size_t i;
    BEGIN(fmi2GetReal);
    if (nvr == 0)
        return fmi2OK;
    NONNULL(vr, "vr[]");
    NONNULL(value, "value[]");
    for (i = 0; i < nvr; ++i)
        if (sa_get_float64(in, fn, vr[i], &value[i]) != SA_OK)
            return fmi2Error;
    return fmi2OK;
}

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
{
    BEGIN(fmi2GetInteger);
    (void)value;
    if (nvr == 0)
        return fmi2OK;
    NONNULL(vr, "vr[]");
    return (fmi2Status)sa_fail(in, "%s: unknown Integer value reference %u (the model has none)", fn, vr[0]);
}

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
{
    size_t i;
    BEGIN(fmi2GetBoolean);
    if (nvr == 0)
        return fmi2OK;
    NONNULL(vr, "vr[]");
    NONNULL(value, "value[]");
    for (i = 0; i < nvr; ++i) {
        int b;
        if (sa_get_boolean(in, fn, vr[i], &b) != SA_OK)
            return fmi2Error;
        value[i] = b ? fmi2True : fmi2False;
    }
    return fmi2OK;
}

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    BEGIN(fmi2GetString);
    (void)value;
    if (nvr == 0)
        return fmi2OK;
    NONNULL(vr, "vr[]");
    return (fmi2Status)sa_fail(in, "%s: unknown String value reference %u (the model has none)", fn, vr[0]);
}

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
{
    size_t i;
    BEGIN(fmi2SetReal);
    if (nvr == 0)
        return fmi2OK;
    NONNULL(vr, "vr[]");
    NONNULL(value, "value[]");
    /* all or nothing: check every value before storing any */
    for (i = 0; i < nvr; ++i)
        if (sa_check_set_float64(in, fn, vr[i], value[i]) != SA_OK)
            return fmi2Error;
    for (i = 0; i < nvr; ++i)
        sa_store_float64(in, vr[i], value[i]);
    return fmi2OK;
}

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
{
    BEGIN(fmi2SetInteger);
    (void)value;
    if (nvr == 0)
        return fmi2OK;
    NONNULL(vr, "vr[]");
    return (fmi2Status)sa_fail(in, "%s: unknown Integer value reference %u (the model has none)", fn, vr[0]);
}

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
{
    BEGIN(fmi2SetBoolean);
    (void)value;
    if (nvr == 0)
        return fmi2OK;
    NONNULL(vr, "vr[]");
    return (fmi2Status)sa_check_set_boolean(in, fn, vr[0]);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    BEGIN(fmi2SetString);
    (void)value;
    if (nvr == 0)
        return fmi2OK;
    NONNULL(vr, "vr[]");
    return (fmi2Status)sa_fail(in, "%s: unknown String value reference %u (the model has none)", fn, vr[0]);
}

/* ---- FMU state --------------------------------------------------------- */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN(fmi2GetFMUstate);
    NONNULL(FMUstate, "FMUstate");
    return (fmi2Status)sa_state_get(in, fn, FMUstate, alloc2, c);
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    BEGIN(fmi2SetFMUstate);
    NONNULL(FMUstate, "FMUstate");
    return (fmi2Status)sa_state_set(in, fn, FMUstate);
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    BEGIN(fmi2FreeFMUstate);
    NONNULL(FMUstate, "FMUstate");
    sa_state_free(FMUstate, free2, c);
    return fmi2OK;
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    BEGIN(fmi2SerializedFMUstateSize);
    NONNULL(FMUstate, "FMUstate");
    NONNULL(size, "size");
    *size = sa_serialized_size();
    return fmi2OK;
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[],
                                 size_t size)
{
    BEGIN(fmi2SerializeFMUstate);
    NONNULL(FMUstate, "FMUstate");
    return (fmi2Status)sa_serialize(in, fn, (const sa_snapshot *)FMUstate,
                                    (unsigned char *)serializedState, size);
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    BEGIN(fmi2DeSerializeFMUstate);
    NONNULL(FMUstate, "FMUstate");
    return (fmi2Status)sa_state_deserialize(in, fn, (const unsigned char *)serializedState, size,
                                            FMUstate, alloc2, c);
}

/* ---- directional derivatives ------------------------------------------ */

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[],
                                        size_t nUnknown, const fmi2ValueReference vKnown_ref[],
                                        size_t nKnown, const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    double seed[SOFTARM_N_FLOAT64] = {0}, out[SOFTARM_N_FLOAT64];
    size_t i;
    char el[64];
    unsigned elem;
    BEGIN(fmi2GetDirectionalDerivative);
    if (nUnknown == 0)
        return fmi2OK;
    NONNULL(vUnknown_ref, "vUnknown_ref[]");
    NONNULL(dvUnknown, "dvUnknown[]");
    if (nKnown > 0) {
        NONNULL(vKnown_ref, "vKnown_ref[]");
        NONNULL(dvKnown, "dvKnown[]");
    }
    for (i = 0; i < nKnown; ++i) {
        const unsigned v = vKnown_ref[i];
        if (!sa_is_known(v)) {
            sa_var_element_name(sa_var_containing(v, &elem), elem, el, sizeof el);
            return (fmi2Status)sa_fail(in, "%s: vKnown_ref[%u] = %u (%s) is not a state q or input q_cmd",
                                       fn, (unsigned)i, v, el);
        }
        seed[v] += dvKnown[i];
    }
    for (i = 0; i < nUnknown; ++i) {
        const unsigned v = vUnknown_ref[i];
        if (!sa_is_unknown(v)) {
            sa_var_element_name(sa_var_containing(v, &elem), elem, el, sizeof el);
            return (fmi2Status)sa_fail(in, "%s: vUnknown_ref[%u] = %u (%s) is not an output or a state derivative",
                                       fn, (unsigned)i, v, el);
        }
    }
    if (sa_dirder_all(in, fn, seed, out) != SA_OK)
        return fmi2Error;
    for (i = 0; i < nUnknown; ++i)
        dvUnknown[i] = out[vUnknown_ref[i]];
    return fmi2OK;
}

/* ---- Model Exchange ----------------------------------------------------- */

fmi2Status fmi2EnterEventMode(fmi2Component c)
{
    BEGIN(fmi2EnterEventMode);
    REQUIRE(SA_MODEL_EXCHANGE);
    sa_enter_event_mode(in);
    return fmi2OK;
}

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *eventInfo)
{
    int defined;
    double next;
    BEGIN(fmi2NewDiscreteStates);
    REQUIRE(SA_MODEL_EXCHANGE);
    NONNULL(eventInfo, "eventInfo");
    if (sa_new_discrete_states(in, fn, &defined, &next) != SA_OK)
        return fmi2Error;
    eventInfo->newDiscreteStatesNeeded = fmi2False;
    eventInfo->terminateSimulation = fmi2False;
    eventInfo->nominalsOfContinuousStatesChanged = fmi2False;
    eventInfo->valuesOfContinuousStatesChanged = fmi2False;
    eventInfo->nextEventTimeDefined = defined ? fmi2True : fmi2False;
    eventInfo->nextEventTime = next;
    return fmi2OK;
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c)
{
    BEGIN(fmi2EnterContinuousTimeMode);
    REQUIRE(SA_MODEL_EXCHANGE);
    return (fmi2Status)sa_enter_continuous_mode(in, fn);
}

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    BEGIN(fmi2CompletedIntegratorStep);
    REQUIRE(SA_MODEL_EXCHANGE);
    (void)noSetFMUStatePriorToCurrentPoint;
    NONNULL(enterEventMode, "enterEventMode");
    NONNULL(terminateSimulation, "terminateSimulation");
    *enterEventMode = sa_completed_integrator_step(in) ? fmi2True : fmi2False;
    *terminateSimulation = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    BEGIN(fmi2SetTime);
    REQUIRE(SA_MODEL_EXCHANGE);
    return (fmi2Status)sa_set_time(in, fn, time);
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    BEGIN(fmi2SetContinuousStates);
    REQUIRE(SA_MODEL_EXCHANGE);
    return (fmi2Status)sa_set_states(in, fn, x, nx);
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    BEGIN(fmi2GetDerivatives);
    REQUIRE(SA_MODEL_EXCHANGE);
    return (fmi2Status)sa_get_derivatives(in, fn, derivatives, nx);
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    BEGIN(fmi2GetEventIndicators);
    REQUIRE(SA_MODEL_EXCHANGE);
    (void)eventIndicators;
    if (ni != 0)
        return (fmi2Status)sa_fail(in, "%s: ni = %u, but the model has no event indicators", fn, (unsigned)ni);
    return fmi2OK;
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    BEGIN(fmi2GetContinuousStates);
    REQUIRE(SA_MODEL_EXCHANGE);
    return (fmi2Status)sa_get_states(in, fn, x, nx);
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    BEGIN(fmi2GetNominalsOfContinuousStates);
    REQUIRE(SA_MODEL_EXCHANGE);
    return (fmi2Status)sa_get_nominals(in, fn, x_nominal, nx);
}

/* ---- Co-Simulation ------------------------------------------------------ */

/* The status queries (Co-Simulation, value non-NULL). */
#define STATUS_BEGIN(fname)                        \
    BEGIN(fname);                                  \
    REQUIRE(SA_CO_SIMULATION);                     \
    NONNULL(value, "value")

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    BEGIN(fmi2SetRealInputDerivatives);
    REQUIRE(SA_CO_SIMULATION);
    (void)vr; (void)order; (void)value;
    if (nvr == 0)
        return fmi2OK;
    return (fmi2Status)sa_fail(in, "%s: not supported (canInterpolateInputs = false)", fn);
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    BEGIN(fmi2GetRealOutputDerivatives);
    REQUIRE(SA_CO_SIMULATION);
    (void)vr; (void)order; (void)value;
    if (nvr == 0)
        return fmi2OK;
    return (fmi2Status)sa_fail(in, "%s: not supported (maxOutputDerivativeOrder = 0)", fn);
}

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint,
                      fmi2Real communicationStepSize, fmi2Boolean noSetFMUStatePriorToCurrentPoint)
{
    BEGIN(fmi2DoStep);
    REQUIRE(SA_CO_SIMULATION);
    (void)noSetFMUStatePriorToCurrentPoint;
    return (fmi2Status)sa_do_step(in, fn, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c)
{
    BEGIN(fmi2CancelStep);
    REQUIRE(SA_CO_SIMULATION);
    return (fmi2Status)sa_fail(in, "%s: not supported (doStep never returns fmi2Pending)", fn);
}

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    STATUS_BEGIN(fmi2GetStatus);
    (void)s;
    *value = fmi2OK;
    return fmi2Discard; /* no asynchronous step is ever pending */
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    STATUS_BEGIN(fmi2GetRealStatus);
    if (s != fmi2LastSuccessfulTime)
        return fmi2Discard;
    *value = in->s.time;
    return fmi2OK;
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    STATUS_BEGIN(fmi2GetIntegerStatus);
    (void)s;
    return fmi2Discard;
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    STATUS_BEGIN(fmi2GetBooleanStatus);
    if (s != fmi2Terminated)
        return fmi2Discard;
    *value = fmi2False;
    return fmi2OK;
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    STATUS_BEGIN(fmi2GetStringStatus);
    (void)s;
    return fmi2Discard;
}
