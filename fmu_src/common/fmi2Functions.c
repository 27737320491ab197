/*
 * fmi2Functions.c - FMI 2.0 Co-Simulation interface shared by the project's
 * Co-Simulation-only FMUs (SoftArmNav, SoftArmSupply): a thin adapter over
 * cs_fmu.c and the model's CS_MODEL.  Model Exchange, FMU state, directional
 * derivatives and input derivatives are not provided (they return fmi2Error
 * with a message); every function the FMI 2.0 headers declare is exported.
 */
#include <stdlib.h>
#include <string.h>

#include "fmi2Functions.h"
#include "fmi2_log.h"
#include "cs_fmu.h"

#define FMI2_MAGIC 0x32534D43u /* "CMS2" */

typedef struct {
    unsigned magic;
    cs_instance in;
    fmi2CallbackLogger logger;
    fmi2CallbackFreeMemory free_memory;
    fmi2ComponentEnvironment env;
} fmi2_inst;

/* One allocation: this wrapper, then the instance's storage and model data (cs_alloc_size). */

/* The FMI 2.0 logger treats the message as a printf format: fmi2_log.h escapes '%'. */
static void emit2(void *host, cs_status st, const char *category, const char *message)
{
    fmi2_inst *c = (fmi2_inst *)host;
    fmi2_log_escaped(c->logger, c->env, c->in.name, (fmi2Status)st, category, message);
}

static cs_instance *get_inst(fmi2Component c)
{
    fmi2_inst *w = (fmi2_inst *)c;
    return (w && w->magic == FMI2_MAGIC) ? &w->in : NULL;
}

#define BEGIN(fname)                 \
    static const char fn[] = fname;  \
    cs_instance *in = get_inst(c);  \
    if (!in)                         \
        return fmi2Error

#define NONNULL(p, label) \
    if (!(p))             \
        return (fmi2Status)cs_fail(in, "%s: argument %s = NULL", fn, label)

#define UNSUPPORTED(fname, what)                                                   \
    {                                                                              \
        BEGIN(fname);                                                              \
        return (fmi2Status)cs_fail(in, "%s: not supported (%s)", fn, what);       \
    }

const char *fmi2GetTypesPlatform(void) { return fmi2TypesPlatform; }

const char *fmi2GetVersion(void) { return fmi2Version; }

fmi2Status fmi2SetDebugLogging(fmi2Component c, fmi2Boolean loggingOn, size_t nCategories,
                               const fmi2String categories[])
{
    BEGIN("fmi2SetDebugLogging");
    (void)fn;
    return (fmi2Status)cs_set_debug_logging(in, loggingOn, nCategories, categories);
}

fmi2Component fmi2Instantiate(fmi2String instanceName, fmi2Type fmuType, fmi2String fmuGUID,
                              fmi2String fmuResourceLocation, const fmi2CallbackFunctions *functions,
                              fmi2Boolean visible, fmi2Boolean loggingOn)
{
    fmi2_inst *w;
    (void)fmuGUID;
    (void)fmuResourceLocation;
    (void)visible;
    (void)loggingOn; /* errors are logged unless switched off with fmi2SetDebugLogging */
    if (!functions)
        return NULL;
    if (!instanceName || !*instanceName) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, "?", fmi2Error, CS_LOG_ERROR,
                              "fmi2Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    if (fmuType != fmi2CoSimulation) {
        if (functions->logger)
            functions->logger(functions->componentEnvironment, instanceName, fmi2Error, CS_LOG_ERROR,
                              "fmi2Instantiate: %s is a Co-Simulation FMU only (fmuType must be "
                              "fmi2CoSimulation)", CS_MODEL.identifier);
        return NULL;
    }
    if (functions->allocateMemory && functions->freeMemory)
        w = (fmi2_inst *)functions->allocateMemory(1, cs_alloc_size(&CS_MODEL, sizeof *w));
    else
        w = (fmi2_inst *)calloc(1, cs_alloc_size(&CS_MODEL, sizeof *w));
    if (!w)
        return NULL;
    w->magic = FMI2_MAGIC;
    w->logger = functions->logger;
    w->free_memory = (functions->allocateMemory && functions->freeMemory) ? functions->freeMemory : NULL;
    w->env = functions->componentEnvironment;
    cs_instance_init(&w->in, &CS_MODEL, w, sizeof *w, 2, instanceName, emit2, w);
    return w;
}

void fmi2FreeInstance(fmi2Component c)
{
    fmi2_inst *w = (fmi2_inst *)c;
    if (!w || w->magic != FMI2_MAGIC)
        return;
    w->magic = 0;
    if (w->free_memory)
        w->free_memory(w);
    else
        free(w);
}

fmi2Status fmi2SetupExperiment(fmi2Component c, fmi2Boolean toleranceDefined, fmi2Real tolerance,
                               fmi2Real startTime, fmi2Boolean stopTimeDefined, fmi2Real stopTime)
{
    BEGIN("fmi2SetupExperiment");
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    if (!cs_allowed(in, CS_INSTANTIATED, fn))
        return fmi2Error;
    in->time = startTime;
    return fmi2OK;
}

fmi2Status fmi2EnterInitializationMode(fmi2Component c)
{
    BEGIN("fmi2EnterInitializationMode");
    return (fmi2Status)cs_enter_init(in, fn, in->time);
}

fmi2Status fmi2ExitInitializationMode(fmi2Component c)
{
    BEGIN("fmi2ExitInitializationMode");
    return (fmi2Status)cs_exit_init(in, fn);
}

fmi2Status fmi2Terminate(fmi2Component c)
{
    BEGIN("fmi2Terminate");
    return (fmi2Status)cs_terminate(in, fn);
}

fmi2Status fmi2Reset(fmi2Component c)
{
    BEGIN("fmi2Reset");
    (void)fn;
    cs_instance_reset(in);
    return fmi2OK;
}

/* ---------------------------------------------------------------- values */

#define GETTER(fname, ctype, getter, conv)                                                       \
    {                                                                                            \
        size_t i;                                                                                \
        BEGIN(fname);                                                                            \
        if (nvr == 0)                                                                            \
            return fmi2OK;                                                                       \
        NONNULL(vr, "vr");                                                                       \
        NONNULL(value, "value");                                                                 \
        for (i = 0; i < nvr; ++i) {                                                              \
            ctype x;                                                                             \
            cs_status st = getter(in, fn, vr[i], &x);                                           \
            if (st != CS_OK)                                                                    \
                return (fmi2Status)st;                                                           \
            value[i] = conv;                                                                     \
        }                                                                                        \
        return fmi2OK;                                                                           \
    }

#define SETTER(fname, setter, conv)                                                              \
    {                                                                                            \
        size_t i;                                                                                \
        BEGIN(fname);                                                                            \
        if (nvr == 0)                                                                            \
            return fmi2OK;                                                                       \
        NONNULL(vr, "vr");                                                                       \
        NONNULL(value, "value");                                                                 \
        for (i = 0; i < nvr; ++i) {                                                              \
            cs_status st = setter(in, fn, vr[i], conv);                                         \
            if (st != CS_OK)                                                                    \
                return (fmi2Status)st;                                                           \
        }                                                                                        \
        return fmi2OK;                                                                           \
    }

fmi2Status fmi2GetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Real value[])
    GETTER("fmi2GetReal", double, cs_get_float64, x)

fmi2Status fmi2GetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Integer value[])
    GETTER("fmi2GetInteger", int, cs_get_int32, x)

fmi2Status fmi2GetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2Boolean value[])
    GETTER("fmi2GetBoolean", int, cs_get_boolean, x ? fmi2True : fmi2False)

fmi2Status fmi2SetReal(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Real value[])
    SETTER("fmi2SetReal", cs_set_float64, value[i])

fmi2Status fmi2SetInteger(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Integer value[])
    SETTER("fmi2SetInteger", cs_set_int32, value[i])

fmi2Status fmi2SetBoolean(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2Boolean value[])
    SETTER("fmi2SetBoolean", cs_set_boolean, value[i] != fmi2False)

fmi2Status fmi2GetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, fmi2String value[])
{
    BEGIN("fmi2GetString");
    (void)value;
    if (nvr == 0)
        return fmi2OK;
    NONNULL(vr, "vr");
    return (fmi2Status)cs_fail(in, "%s: %s has no String variables (value reference %u)", fn,
                               CS_MODEL.identifier, (unsigned)vr[0]);
}

fmi2Status fmi2SetString(fmi2Component c, const fmi2ValueReference vr[], size_t nvr, const fmi2String value[])
{
    BEGIN("fmi2SetString");
    (void)value;
    if (nvr == 0)
        return fmi2OK;
    NONNULL(vr, "vr");
    return (fmi2Status)cs_fail(in, "%s: %s has no String variables (value reference %u)", fn,
                               CS_MODEL.identifier, (unsigned)vr[0]);
}

/* ---------------------------------------------------------------- not provided */

fmi2Status fmi2GetFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)FMUstate;
    UNSUPPORTED("fmi2GetFMUstate", "canGetAndSetFMUstate = false")
}

fmi2Status fmi2SetFMUstate(fmi2Component c, fmi2FMUstate FMUstate)
{
    (void)FMUstate;
    UNSUPPORTED("fmi2SetFMUstate", "canGetAndSetFMUstate = false")
}

fmi2Status fmi2FreeFMUstate(fmi2Component c, fmi2FMUstate *FMUstate)
{
    (void)FMUstate;
    UNSUPPORTED("fmi2FreeFMUstate", "canGetAndSetFMUstate = false")
}

fmi2Status fmi2SerializedFMUstateSize(fmi2Component c, fmi2FMUstate FMUstate, size_t *size)
{
    (void)FMUstate;
    (void)size;
    UNSUPPORTED("fmi2SerializedFMUstateSize", "canSerializeFMUstate = false")
}

fmi2Status fmi2SerializeFMUstate(fmi2Component c, fmi2FMUstate FMUstate, fmi2Byte serializedState[], size_t size)
{
    (void)FMUstate;
    (void)serializedState;
    (void)size;
    UNSUPPORTED("fmi2SerializeFMUstate", "canSerializeFMUstate = false")
}

fmi2Status fmi2DeSerializeFMUstate(fmi2Component c, const fmi2Byte serializedState[], size_t size,
                                   fmi2FMUstate *FMUstate)
{
    (void)serializedState;
    (void)size;
    (void)FMUstate;
    UNSUPPORTED("fmi2DeSerializeFMUstate", "canSerializeFMUstate = false")
}

fmi2Status fmi2GetDirectionalDerivative(fmi2Component c, const fmi2ValueReference vUnknown_ref[], size_t nUnknown,
                                        const fmi2ValueReference vKnown_ref[], size_t nKnown,
                                        const fmi2Real dvKnown[], fmi2Real dvUnknown[])
{
    (void)vUnknown_ref;
    (void)nUnknown;
    (void)vKnown_ref;
    (void)nKnown;
    (void)dvKnown;
    (void)dvUnknown;
    UNSUPPORTED("fmi2GetDirectionalDerivative", "providesDirectionalDerivative = false")
}

fmi2Status fmi2EnterEventMode(fmi2Component c) UNSUPPORTED("fmi2EnterEventMode", "Co-Simulation only")

fmi2Status fmi2NewDiscreteStates(fmi2Component c, fmi2EventInfo *fmi2eventInfo)
{
    (void)fmi2eventInfo;
    UNSUPPORTED("fmi2NewDiscreteStates", "Co-Simulation only")
}

fmi2Status fmi2EnterContinuousTimeMode(fmi2Component c) UNSUPPORTED("fmi2EnterContinuousTimeMode", "Co-Simulation only")

fmi2Status fmi2CompletedIntegratorStep(fmi2Component c, fmi2Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi2Boolean *enterEventMode, fmi2Boolean *terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)enterEventMode;
    (void)terminateSimulation;
    UNSUPPORTED("fmi2CompletedIntegratorStep", "Co-Simulation only")
}

fmi2Status fmi2SetTime(fmi2Component c, fmi2Real time)
{
    (void)time;
    UNSUPPORTED("fmi2SetTime", "Co-Simulation only")
}

fmi2Status fmi2SetContinuousStates(fmi2Component c, const fmi2Real x[], size_t nx)
{
    (void)x;
    (void)nx;
    UNSUPPORTED("fmi2SetContinuousStates", "Co-Simulation only")
}

fmi2Status fmi2GetDerivatives(fmi2Component c, fmi2Real derivatives[], size_t nx)
{
    (void)derivatives;
    (void)nx;
    UNSUPPORTED("fmi2GetDerivatives", "Co-Simulation only")
}

fmi2Status fmi2GetEventIndicators(fmi2Component c, fmi2Real eventIndicators[], size_t ni)
{
    (void)eventIndicators;
    (void)ni;
    UNSUPPORTED("fmi2GetEventIndicators", "Co-Simulation only")
}

fmi2Status fmi2GetContinuousStates(fmi2Component c, fmi2Real x[], size_t nx)
{
    (void)x;
    (void)nx;
    UNSUPPORTED("fmi2GetContinuousStates", "Co-Simulation only")
}

fmi2Status fmi2GetNominalsOfContinuousStates(fmi2Component c, fmi2Real x_nominal[], size_t nx)
{
    (void)x_nominal;
    (void)nx;
    UNSUPPORTED("fmi2GetNominalsOfContinuousStates", "Co-Simulation only")
}

fmi2Status fmi2SetRealInputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                       const fmi2Integer order[], const fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    UNSUPPORTED("fmi2SetRealInputDerivatives", "canInterpolateInputs = false")
}

fmi2Status fmi2GetRealOutputDerivatives(fmi2Component c, const fmi2ValueReference vr[], size_t nvr,
                                        const fmi2Integer order[], fmi2Real value[])
{
    (void)vr;
    (void)nvr;
    (void)order;
    (void)value;
    UNSUPPORTED("fmi2GetRealOutputDerivatives", "maxOutputDerivativeOrder = 0")
}

/* ---------------------------------------------------------------- stepping */

fmi2Status fmi2DoStep(fmi2Component c, fmi2Real currentCommunicationPoint, fmi2Real communicationStepSize,
                      fmi2Boolean noSetFMUStatePriorToCurrentCommunicationPoint)
{
    BEGIN("fmi2DoStep");
    (void)noSetFMUStatePriorToCurrentCommunicationPoint;
    return (fmi2Status)cs_do_step(in, fn, currentCommunicationPoint, communicationStepSize);
}

fmi2Status fmi2CancelStep(fmi2Component c) UNSUPPORTED("fmi2CancelStep", "doStep never returns fmi2Pending")

fmi2Status fmi2GetStatus(fmi2Component c, const fmi2StatusKind s, fmi2Status *value)
{
    (void)s;
    (void)value;
    UNSUPPORTED("fmi2GetStatus", "doStep never returns fmi2Pending")
}

fmi2Status fmi2GetRealStatus(fmi2Component c, const fmi2StatusKind s, fmi2Real *value)
{
    BEGIN("fmi2GetRealStatus");
    NONNULL(value, "value");
    if (s == fmi2LastSuccessfulTime) {
        *value = in->time;
        return fmi2OK;
    }
    return (fmi2Status)cs_fail(in, "%s: status kind %d not provided (only fmi2LastSuccessfulTime)", fn, (int)s);
}

fmi2Status fmi2GetIntegerStatus(fmi2Component c, const fmi2StatusKind s, fmi2Integer *value)
{
    (void)s;
    (void)value;
    UNSUPPORTED("fmi2GetIntegerStatus", "no integer status")
}

fmi2Status fmi2GetBooleanStatus(fmi2Component c, const fmi2StatusKind s, fmi2Boolean *value)
{
    BEGIN("fmi2GetBooleanStatus");
    NONNULL(value, "value");
    if (s == fmi2Terminated) {
        *value = fmi2False;
        return fmi2OK;
    }
    return (fmi2Status)cs_fail(in, "%s: status kind %d not provided (only fmi2Terminated)", fn, (int)s);
}

fmi2Status fmi2GetStringStatus(fmi2Component c, const fmi2StatusKind s, fmi2String *value)
{
    (void)s;
    (void)value;
    UNSUPPORTED("fmi2GetStringStatus", "no string status")
}
