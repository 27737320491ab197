/*
 * fmi3Functions.c - FMI 3.0 Co-Simulation interface shared by the project's
 * Co-Simulation-only FMUs (SoftArmNav, SoftArmSupply): a thin adapter over
 * cs_fmu.c and the model's CS_MODEL.  FMI 3.0 addresses an array variable by its base
 * value reference and transfers all its elements (row-major).  Model
 * Exchange, Scheduled Execution, event mode, clocks, FMU state and
 * derivatives are not provided: those functions return fmi3Error with a
 * message.  Every function the FMI 3.0 headers declare is exported.
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "cs_fmu.h"

#define FMI3_MAGIC 0x33534D43u /* "CMS3" */

typedef struct {
    unsigned magic;
    cs_instance in;
    fmi3LogMessageCallback logger;
    fmi3InstanceEnvironment env;
} fmi3_inst;

static void emit3(void *host, cs_status st, const char *category, const char *message)
{
    fmi3_inst *c = (fmi3_inst *)host;
    if (c->logger)
        c->logger(c->env, (fmi3Status)st, category, message);
}

static cs_instance *get_inst(fmi3Instance c)
{
    fmi3_inst *w = (fmi3_inst *)c;
    return (w && w->magic == FMI3_MAGIC) ? &w->in : NULL;
}

#define BEGIN(fname)                    \
    static const char fn[] = fname;     \
    cs_instance *in = get_inst(instance); \
    if (!in)                            \
        return fmi3Error

#define NONNULL(p, label) \
    if (!(p))             \
        return (fmi3Status)cs_fail(in, "%s: argument %s = NULL", fn, label)

static fmi3Status unsupported(fmi3Instance instance, const char *fname)
{
    cs_instance *in = get_inst(instance);
    if (!in)
        return fmi3Error;
    return (fmi3Status)cs_fail(in, "%s: not supported by %s (Co-Simulation with %s variables; no event mode, "
                                   "clocks, FMU state or derivatives)", fname, CS_MODEL.identifier,
                               CS_MODEL.types_phrase);
}

/* fmt holds one %s: the modelIdentifier (the FMI 3.0 logger takes a plain message). */
static void log_formatted(fmi3InstanceEnvironment env, fmi3LogMessageCallback log, const char *fmt)
{
    char buf[512];
    if (!log)
        return;
    snprintf(buf, sizeof buf, fmt, CS_MODEL.identifier);
    log(env, fmi3Error, CS_LOG_ERROR, buf);
}

static void log_instantiate_error(fmi3InstanceEnvironment env, fmi3LogMessageCallback log, const char *fn)
{
    char fmt[256];
    snprintf(fmt, sizeof fmt, "%s: %%s is a Co-Simulation FMU only", fn);
    log_formatted(env, log, fmt);
}

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    BEGIN("fmi3SetDebugLogging");
    (void)fn;
    return (fmi3Status)cs_set_debug_logging(in, loggingOn, nCategories, categories);
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                          fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    log_instantiate_error(instanceEnvironment, logMessage, "fmi3InstantiateModelExchange");
    return NULL;
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible, fmi3Boolean loggingOn,
                                         fmi3Boolean eventModeUsed, fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    fmi3_inst *w;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)earlyReturnAllowed;
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    if (!instanceName || !*instanceName) {
        if (logMessage)
            logMessage(instanceEnvironment, fmi3Error, CS_LOG_ERROR,
                       "fmi3InstantiateCoSimulation: instanceName must be a non-empty string");
        return NULL;
    }
    if (eventModeUsed) {
        if (logMessage)
            log_formatted(instanceEnvironment, logMessage,
                          "fmi3InstantiateCoSimulation: eventModeUsed = true, but %s has no event mode "
                          "(hasEventMode = false)");
        return NULL;
    }
    w = (fmi3_inst *)calloc(1, cs_alloc_size(&CS_MODEL, sizeof *w));
    if (!w)
        return NULL;
    w->magic = FMI3_MAGIC;
    w->logger = logMessage;
    w->env = instanceEnvironment;
    cs_instance_init(&w->in, &CS_MODEL, w, sizeof *w, 3, instanceName, emit3, w);
    return w;
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName;
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)loggingOn;
    (void)clockUpdate;
    (void)lockPreemption;
    (void)unlockPreemption;
    log_instantiate_error(instanceEnvironment, logMessage, "fmi3InstantiateScheduledExecution");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    fmi3_inst *w = (fmi3_inst *)instance;
    if (!w || w->magic != FMI3_MAGIC)
        return;
    w->magic = 0;
    free(w);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined, fmi3Float64 tolerance,
                                       fmi3Float64 startTime, fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    BEGIN("fmi3EnterInitializationMode");
    (void)toleranceDefined;
    (void)tolerance;
    (void)stopTimeDefined;
    (void)stopTime;
    return (fmi3Status)cs_enter_init(in, fn, startTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    BEGIN("fmi3ExitInitializationMode");
    return (fmi3Status)cs_exit_init(in, fn);
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    BEGIN("fmi3Terminate");
    return (fmi3Status)cs_terminate(in, fn);
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    BEGIN("fmi3Reset");
    (void)fn;
    cs_instance_reset(in);
    return fmi3OK;
}

fmi3Status fmi3EnterStepMode(fmi3Instance instance) { return unsupported(instance, "fmi3EnterStepMode"); }

/* ---------------------------------------------------------------- values */

/* The variables of vrs (base value references) must be of type and hold nValues elements. */
static int check_array_call(cs_instance *in, const char *fn, const fmi3ValueReference vrs[], size_t nvr,
                            size_t nValues, int type)
{
    static const char *const tn[] = {"Float64", "Int32", "Boolean"};
    size_t i, total = 0;
    for (i = 0; i < nvr; ++i) {
        const cs_var *v = cs_var_at_base(in->model, vrs[i]);
        if (!v) {
            cs_fail(in, "%s: value reference %u is not the value reference of a variable", fn, (unsigned)vrs[i]);
            return 0;
        }
        if (v->type != type) {
            cs_fail(in, "%s: variable %s (value reference %u) is %s, not %s", fn, v->name, (unsigned)vrs[i],
                     tn[v->type], tn[type]);
            return 0;
        }
        total += v->size;
    }
    if (total != nValues) {
        cs_fail(in, "%s: nValues = %u, but the %u variables hold %u values", fn, (unsigned)nValues, (unsigned)nvr,
                 (unsigned)total);
        return 0;
    }
    return 1;
}

#define GETTER(fname, T, ctype, getter, conv)                                                    \
    {                                                                                              \
        size_t i, k = 0;                                                                           \
        BEGIN(fname);                                                                              \
        if (nValueReferences == 0)                                                                 \
            return fmi3OK;                                                                         \
        NONNULL(valueReferences, "valueReferences");                                               \
        NONNULL(values, "values");                                                                 \
        if (!check_array_call(in, fn, valueReferences, nValueReferences, nValues, T))              \
            return fmi3Error;                                                                      \
        for (i = 0; i < nValueReferences; ++i) {                                                   \
            const cs_var *v = cs_var_at_base(in->model, valueReferences[i]);                       \
            unsigned e;                                                                            \
            for (e = 0; e < v->size; ++e) {                                                        \
                ctype x;                                                                           \
                cs_status st = getter(in, fn, v->vr + e, &x);                                      \
                if (st != CS_OK)                                                                   \
                    return (fmi3Status)st;                                                         \
                values[k++] = conv;                                                                \
            }                                                                                      \
        }                                                                                          \
        return fmi3OK;                                                                             \
    }

#define SETTER(fname, T, setter, conv)                                                           \
    {                                                                                              \
        size_t i, k = 0;                                                                           \
        BEGIN(fname);                                                                              \
        if (nValueReferences == 0)                                                                 \
            return fmi3OK;                                                                         \
        NONNULL(valueReferences, "valueReferences");                                               \
        NONNULL(values, "values");                                                                 \
        if (!check_array_call(in, fn, valueReferences, nValueReferences, nValues, T))              \
            return fmi3Error;                                                                      \
        for (i = 0; i < nValueReferences; ++i) {                                                   \
            const cs_var *v = cs_var_at_base(in->model, valueReferences[i]);                       \
            unsigned e;                                                                            \
            for (e = 0; e < v->size; ++e, ++k) {                                                   \
                cs_status st = setter(in, fn, v->vr + e, conv);                                    \
                if (st != CS_OK)                                                                   \
                    return (fmi3Status)st;                                                         \
            }                                                                                      \
        }                                                                                          \
        return fmi3OK;                                                                             \
    }

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Float64 values[], size_t nValues)
    GETTER("fmi3GetFloat64", CS_T_FLOAT64, double, cs_get_float64, x)

fmi3Status fmi3GetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        fmi3Int32 values[], size_t nValues)
    GETTER("fmi3GetInt32", CS_T_INT32, int, cs_get_int32, (fmi3Int32)x)

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          fmi3Boolean values[], size_t nValues)
    GETTER("fmi3GetBoolean", CS_T_BOOLEAN, int, cs_get_boolean, x ? fmi3True : fmi3False)

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Float64 values[], size_t nValues)
    SETTER("fmi3SetFloat64", CS_T_FLOAT64, cs_set_float64, values[k])

fmi3Status fmi3SetInt32(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                        const fmi3Int32 values[], size_t nValues)
    SETTER("fmi3SetInt32", CS_T_INT32, cs_set_int32, (int)values[k])

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences,
                          const fmi3Boolean values[], size_t nValues)
    SETTER("fmi3SetBoolean", CS_T_BOOLEAN, cs_set_boolean, values[k] ? 1 : 0)

/* ---------------------------------------------------------------- stepping */

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    cs_status st;
    BEGIN("fmi3DoStep");
    (void)noSetFMUStatePriorToCurrentPoint;
    NONNULL(eventHandlingNeeded, "eventHandlingNeeded");
    NONNULL(terminateSimulation, "terminateSimulation");
    NONNULL(earlyReturn, "earlyReturn");
    NONNULL(lastSuccessfulTime, "lastSuccessfulTime");
    *eventHandlingNeeded = fmi3False;
    *terminateSimulation = fmi3False;
    *earlyReturn = fmi3False;
    st = cs_do_step(in, fn, currentCommunicationPoint, communicationStepSize);
    *lastSuccessfulTime = in->time;
    return (fmi3Status)st;
}

/* ---------------------------------------------------------------- not provided */

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterEventMode");
}

/* The array getters and setters of the types the models have none of (FMI 3.0 signatures). */
#define UNSUPPORTED_GET(T)                                                                         \
    fmi3Status fmi3Get##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],       \
                          size_t nValueReferences, fmi3##T values[], size_t nValues)               \
    {                                                                                              \
        (void)valueReferences;                                                                     \
        (void)nValueReferences;                                                                    \
        (void)values;                                                                              \
        (void)nValues;                                                                             \
        return unsupported(instance, "fmi3Get" #T);                                                \
    }
#define UNSUPPORTED_SET(T)                                                                         \
    fmi3Status fmi3Set##T(fmi3Instance instance, const fmi3ValueReference valueReferences[],       \
                          size_t nValueReferences, const fmi3##T values[], size_t nValues)         \
    {                                                                                              \
        (void)valueReferences;                                                                     \
        (void)nValueReferences;                                                                    \
        (void)values;                                                                              \
        (void)nValues;                                                                             \
        return unsupported(instance, "fmi3Set" #T);                                                \
    }

UNSUPPORTED_GET(Float32)
UNSUPPORTED_GET(Int8)
UNSUPPORTED_GET(UInt8)
UNSUPPORTED_GET(Int16)
UNSUPPORTED_GET(UInt16)
UNSUPPORTED_GET(UInt32)
UNSUPPORTED_GET(Int64)
UNSUPPORTED_GET(UInt64)
UNSUPPORTED_GET(String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return unsupported(instance, "fmi3GetBinary");
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Clock values[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)values;
    return unsupported(instance, "fmi3GetClock");
}

UNSUPPORTED_SET(Float32)
UNSUPPORTED_SET(Int8)
UNSUPPORTED_SET(UInt8)
UNSUPPORTED_SET(Int16)
UNSUPPORTED_SET(UInt16)
UNSUPPORTED_SET(UInt32)
UNSUPPORTED_SET(Int64)
UNSUPPORTED_SET(UInt64)
UNSUPPORTED_SET(String)

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[], size_t nValues)
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)valueSizes;
    (void)values;
    (void)nValues;
    return unsupported(instance, "fmi3SetBinary");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Clock values[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)values;
    return unsupported(instance, "fmi3SetClock");
}

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference, size_t* nDependencies)
{
    (void)valueReference;
    (void)nDependencies;
    return unsupported(instance, "fmi3GetNumberOfVariableDependencies");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent, size_t elementIndicesOfDependent[], fmi3ValueReference independents[], size_t elementIndicesOfIndependents[], fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    (void)dependent;
    (void)elementIndicesOfDependent;
    (void)independents;
    (void)elementIndicesOfIndependents;
    (void)dependencyKinds;
    (void)nDependencies;
    return unsupported(instance, "fmi3GetVariableDependencies");
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState* FMUState)
{
    (void)FMUState;
    return unsupported(instance, "fmi3GetFMUState");
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    (void)FMUState;
    return unsupported(instance, "fmi3SetFMUState");
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState* FMUState)
{
    (void)FMUState;
    return unsupported(instance, "fmi3FreeFMUState");
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t* size)
{
    (void)FMUState;
    (void)size;
    return unsupported(instance, "fmi3SerializedFMUStateSize");
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[], size_t size)
{
    (void)FMUState;
    (void)serializedState;
    (void)size;
    return unsupported(instance, "fmi3SerializeFMUState");
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size, fmi3FMUState* FMUState)
{
    (void)serializedState;
    (void)size;
    (void)FMUState;
    return unsupported(instance, "fmi3DeserializeFMUState");
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetDirectionalDerivative");
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[], size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns, const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[], size_t nSensitivity)
{
    (void)unknowns;
    (void)nUnknowns;
    (void)knowns;
    (void)nKnowns;
    (void)seed;
    (void)nSeed;
    (void)sensitivity;
    (void)nSensitivity;
    return unsupported(instance, "fmi3GetAdjointDerivative");
}

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterConfigurationMode");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3ExitConfigurationMode");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 intervals[], fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalDecimal");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[], fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    (void)qualifiers;
    return unsupported(instance, "fmi3GetIntervalFraction");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    return unsupported(instance, "fmi3GetShiftDecimal");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return unsupported(instance, "fmi3GetShiftFraction");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)intervals;
    return unsupported(instance, "fmi3SetIntervalDecimal");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return unsupported(instance, "fmi3SetIntervalFraction");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)shifts;
    return unsupported(instance, "fmi3SetShiftDecimal");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3UInt64 counters[], const fmi3UInt64 resolutions[])
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)counters;
    (void)resolutions;
    return unsupported(instance, "fmi3SetShiftFraction");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EvaluateDiscreteStates");
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean* discreteStatesNeedUpdate, fmi3Boolean* terminateSimulation, fmi3Boolean* nominalsOfContinuousStatesChanged, fmi3Boolean* valuesOfContinuousStatesChanged, fmi3Boolean* nextEventTimeDefined, fmi3Float64* nextEventTime)
{
    (void)discreteStatesNeedUpdate;
    (void)terminateSimulation;
    (void)nominalsOfContinuousStatesChanged;
    (void)valuesOfContinuousStatesChanged;
    (void)nextEventTimeDefined;
    (void)nextEventTime;
    return unsupported(instance, "fmi3UpdateDiscreteStates");
}

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    return unsupported(instance, "fmi3EnterContinuousTimeMode");
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint, fmi3Boolean* enterEventMode, fmi3Boolean* terminateSimulation)
{
    (void)noSetFMUStatePriorToCurrentPoint;
    (void)enterEventMode;
    (void)terminateSimulation;
    return unsupported(instance, "fmi3CompletedIntegratorStep");
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    (void)time;
    return unsupported(instance, "fmi3SetTime");
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates;
    (void)nContinuousStates;
    return unsupported(instance, "fmi3SetContinuousStates");
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[], size_t nContinuousStates)
{
    (void)derivatives;
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStateDerivatives");
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    (void)eventIndicators;
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetEventIndicators");
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[], size_t nContinuousStates)
{
    (void)continuousStates;
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetContinuousStates");
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[], size_t nContinuousStates)
{
    (void)nominals;
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNominalsOfContinuousStates");
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t* nEventIndicators)
{
    (void)nEventIndicators;
    return unsupported(instance, "fmi3GetNumberOfEventIndicators");
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t* nContinuousStates)
{
    (void)nContinuousStates;
    return unsupported(instance, "fmi3GetNumberOfContinuousStates");
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[], size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[], size_t nValues)
{
    (void)valueReferences;
    (void)nValueReferences;
    (void)orders;
    (void)values;
    (void)nValues;
    return unsupported(instance, "fmi3GetOutputDerivatives");
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference, fmi3Float64 activationTime)
{
    (void)clockReference;
    (void)activationTime;
    return unsupported(instance, "fmi3ActivateModelPartition");
}

