/*
 * fmi3Functions.c - FMI 3.0 interface of the SoftArm FMU (Model Exchange and
 * Co-Simulation).  A thin adapter over the generic glue (fmu_instance.h).
 * FMI 3.0 addresses an
 * array variable by its base value reference and transfers all its elements
 * (row-major); the independent variable time has value reference 0.
 *
 * Log categories: logEvents, logStatusWarning, logStatusError.  Errors are
 * logged even with loggingOn = false (unless switched off with
 * fmi3SetDebugLogging); every fmi3Error return moves the instance to the
 * Error state, left only by fmi3Reset or a successful fmi3SetFMUState.
 * Not provided (return fmi3Error with a message): Scheduled Execution,
 * clocks, configuration mode, variable dependencies, output derivatives.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "fmi3Functions.h"
#include "fmu_instance.h"

#define FMI3_MAGIC 0x33414153u /* "SAA3" */

typedef struct {
    uint32_t magic;
    sa_instance in;
    fmi3InstanceEnvironment env;
    fmi3LogMessageCallback log;
} fmi3_inst;

static void emit3(void *host, sa_status st, const char *category, const char *message)
{
    fmi3_inst *w = (fmi3_inst *)host;
    if (w->log)
        w->log(w->env, (fmi3Status)st, category, message);
}

static sa_instance *get_inst(fmi3Instance instance)
{
    fmi3_inst *w = (fmi3_inst *)instance;
    if (!w || w->magic != FMI3_MAGIC)
        return NULL;
    return &w->in;
}

/* Instance and call-sequence check at the top of every function (the
 * modes it may be called in: MASK_<name>, fmu_modes.h). */
#define BEGIN(fname)                                \
    static const char fn[] = #fname;                \
    sa_instance *in = get_inst(instance);           \
    if (!in)                                        \
        return fmi3Error;                           \
    if (!sa_allowed(in, MASK_##fname, fn))          \
        return fmi3Error

#define REQUIRE(iface)                              \
    if (!sa_require_interface(in, (iface), fn))     \
        return fmi3Error

#define NONNULL(ptr, label)                                                 \
    if (!(ptr))                                                             \
        return (fmi3Status)sa_fail(in, "%s: argument %s = NULL", fn, label)

#define NOT_PROVIDED(fname, what)                                           \
    do {                                                                    \
        sa_instance *in_ = get_inst(instance);                              \
        if (!in_)                                                           \
            return fmi3Error;                                               \
        return (fmi3Status)sa_fail(in_, "%s: not provided by this FMU (%s)", fname, what); \
    } while (0)

/* ------------------------------------------------------------------------ */

const char *fmi3GetVersion(void) { return fmi3Version; }

fmi3Status fmi3SetDebugLogging(fmi3Instance instance, fmi3Boolean loggingOn, size_t nCategories,
                               const fmi3String categories[])
{
    BEGIN(fmi3SetDebugLogging);
    return (fmi3Status)sa_set_debug_logging(in, fn, loggingOn, nCategories, categories);
}

static fmi3Instance instantiate(const char *fn, fmi3String instanceName, sa_interface type,
                                fmi3Boolean loggingOn, fmi3InstanceEnvironment env,
                                fmi3LogMessageCallback log, int event_mode_used)
{
    fmi3_inst *w;
    sa_config cfg;
    if (!instanceName || !*instanceName) {
        if (log)
            log(env, fmi3Error, SA_LOG_ERROR, "fmi3Instantiate: instanceName must be a non-empty string");
        return NULL;
    }
    w = (fmi3_inst *)calloc(1, sizeof *w);
    if (!w) {
        if (log)
            log(env, fmi3Error, SA_LOG_ERROR, "fmi3Instantiate: out of memory");
        return NULL;
    }
    w->magic = FMI3_MAGIC;
    w->env = env;
    w->log = log;
    cfg.fmi_version = 3;
    cfg.type = type;
    cfg.event_mode_used = event_mode_used ? 1 : 0;
    sa_instance_init(&w->in, &cfg, instanceName, loggingOn, emit3, w);
    sa_log_event(&w->in, "%s: %s instance \"%s\"", fn,
                 type == SA_MODEL_EXCHANGE ? "Model Exchange" : "Co-Simulation", w->in.name);
    return w;
}

fmi3Instance fmi3InstantiateModelExchange(fmi3String instanceName, fmi3String instantiationToken,
                                          fmi3String resourcePath, fmi3Boolean visible,
                                          fmi3Boolean loggingOn, fmi3InstanceEnvironment instanceEnvironment,
                                          fmi3LogMessageCallback logMessage)
{
    (void)instantiationToken; (void)resourcePath; (void)visible;
    return instantiate("fmi3InstantiateModelExchange", instanceName, SA_MODEL_EXCHANGE, loggingOn,
                       instanceEnvironment, logMessage, 0);
}

fmi3Instance fmi3InstantiateCoSimulation(fmi3String instanceName, fmi3String instantiationToken,
                                         fmi3String resourcePath, fmi3Boolean visible,
                                         fmi3Boolean loggingOn, fmi3Boolean eventModeUsed,
                                         fmi3Boolean earlyReturnAllowed,
                                         const fmi3ValueReference requiredIntermediateVariables[],
                                         size_t nRequiredIntermediateVariables,
                                         fmi3InstanceEnvironment instanceEnvironment,
                                         fmi3LogMessageCallback logMessage,
                                         fmi3IntermediateUpdateCallback intermediateUpdate)
{
    (void)instantiationToken;
    (void)resourcePath;
    (void)visible;
    (void)earlyReturnAllowed; /* never returns early */
    (void)requiredIntermediateVariables;
    (void)nRequiredIntermediateVariables;
    (void)intermediateUpdate;
    return instantiate("fmi3InstantiateCoSimulation", instanceName, SA_CO_SIMULATION, loggingOn,
                       instanceEnvironment, logMessage, eventModeUsed);
}

fmi3Instance fmi3InstantiateScheduledExecution(fmi3String instanceName, fmi3String instantiationToken,
                                               fmi3String resourcePath, fmi3Boolean visible,
                                               fmi3Boolean loggingOn,
                                               fmi3InstanceEnvironment instanceEnvironment,
                                               fmi3LogMessageCallback logMessage,
                                               fmi3ClockUpdateCallback clockUpdate,
                                               fmi3LockPreemptionCallback lockPreemption,
                                               fmi3UnlockPreemptionCallback unlockPreemption)
{
    (void)instanceName; (void)instantiationToken; (void)resourcePath; (void)visible;
    (void)loggingOn; (void)clockUpdate; (void)lockPreemption; (void)unlockPreemption;
    if (logMessage)
        logMessage(instanceEnvironment, fmi3Error, SA_LOG_ERROR,
                   "fmi3InstantiateScheduledExecution: Scheduled Execution is not provided by this FMU");
    return NULL;
}

void fmi3FreeInstance(fmi3Instance instance)
{
    fmi3_inst *w = (fmi3_inst *)instance;
    if (!get_inst(instance))
        return;
    w->magic = 0;
    free(w);
}

fmi3Status fmi3EnterInitializationMode(fmi3Instance instance, fmi3Boolean toleranceDefined,
                                       fmi3Float64 tolerance, fmi3Float64 startTime,
                                       fmi3Boolean stopTimeDefined, fmi3Float64 stopTime)
{
    BEGIN(fmi3EnterInitializationMode);
    (void)toleranceDefined; (void)tolerance; (void)stopTimeDefined; (void)stopTime;
    return (fmi3Status)sa_enter_init(in, fn, startTime);
}

fmi3Status fmi3ExitInitializationMode(fmi3Instance instance)
{
    BEGIN(fmi3ExitInitializationMode);
    return (fmi3Status)sa_exit_init(in, fn);
}

fmi3Status fmi3EnterEventMode(fmi3Instance instance)
{
    BEGIN(fmi3EnterEventMode);
    if (in->cfg.type == SA_CO_SIMULATION && !in->cfg.event_mode_used)
        return (fmi3Status)sa_fail(in, "%s: Illegal call sequence: Co-Simulation instance "
                                       "instantiated with eventModeUsed = false", fn);
    sa_enter_event_mode(in);
    return fmi3OK;
}

fmi3Status fmi3Terminate(fmi3Instance instance)
{
    BEGIN(fmi3Terminate);
    return (fmi3Status)sa_terminate(in);
}

fmi3Status fmi3Reset(fmi3Instance instance)
{
    BEGIN(fmi3Reset);
    sa_instance_reset(in);
    sa_log_event(in, "%s: back to Instantiated with start values", fn);
    return fmi3OK;
}

/* ---- values -------------------------------------------------------------- */

/* Validates FMI 3.0 value references of type t and returns the number of
 * scalar values they address (or (size_t)-1 after logging an error). */
static size_t count_values(sa_instance *in, const char *fn, const fmi3ValueReference vr[], size_t nvr,
                           int type, const char *tname)
{
    size_t i, total = 0;
    for (i = 0; i < nvr; ++i) {
        const sa_var *v = sa_var_at_base(vr[i]);
        if (!v || v->type != type) {
            sa_fail(in, "%s: unknown %s value reference %u", fn, tname, vr[i]);
            return (size_t)-1;
        }
        total += v->size;
    }
    return total;
}

/* The arguments of a get or set of nvr > 0 variables of type t: non-NULL
 * arrays, value references of that type, and nValues matching them. */
static fmi3Status check_values_args(sa_instance *in, const char *fn, const fmi3ValueReference vr[], size_t nvr,
                                    const void *values, size_t nValues, int type, const char *tname)
{
    size_t expected;
    NONNULL(vr, "valueReferences[]");
    NONNULL(values, "values[]");
    expected = count_values(in, fn, vr, nvr, type, tname);
    if (expected == (size_t)-1)
        return fmi3Error;
    if (expected != nValues)
        return (fmi3Status)sa_fail(in, "%s: nValues = %u, but the value references address %u values",
                                   fn, (unsigned)nValues, (unsigned)expected);
    return fmi3OK;
}

fmi3Status fmi3GetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Float64 values[], size_t nValues)
{
    size_t i, k = 0;
    BEGIN(fmi3GetFloat64);
    if (nValueReferences == 0)
        return fmi3OK;
    if (check_values_args(in, fn, valueReferences, nValueReferences, values, nValues, SA_T_FLOAT64, "Float64") != fmi3OK)
        return fmi3Error;
    for (i = 0; i < nValueReferences; ++i) {
        const sa_var *v = sa_var_at_base(valueReferences[i]);
        unsigned e;
        for (e = 0; e < v->size; ++e)
            if (sa_get_float64(in, fn, v->vr + e, &values[k++]) != SA_OK)
                return fmi3Error;
    }
    return fmi3OK;
}

fmi3Status fmi3SetFloat64(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Float64 values[], size_t nValues)
{
    size_t i, k;
    BEGIN(fmi3SetFloat64);
    if (nValueReferences == 0)
        return fmi3OK;
    if (check_values_args(in, fn, valueReferences, nValueReferences, values, nValues, SA_T_FLOAT64, "Float64") != fmi3OK)
        return fmi3Error;
    /* all or nothing: check every value before storing any */
    for (i = 0, k = 0; i < nValueReferences; ++i) {
        const sa_var *v = sa_var_at_base(valueReferences[i]);
        if (sa_check_set_float64_array(in, fn, v, values + k) != SA_OK)
            return fmi3Error;
        k += v->size;
    }
    for (i = 0, k = 0; i < nValueReferences; ++i) {
        const sa_var *v = sa_var_at_base(valueReferences[i]);
        unsigned e;
        for (e = 0; e < v->size; ++e, ++k)
            sa_store_float64(in, v->vr + e, values[k]);
    }
    return fmi3OK;
}

fmi3Status fmi3GetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, fmi3Boolean values[], size_t nValues)
{
    size_t i, k = 0;
    BEGIN(fmi3GetBoolean);
    if (nValueReferences == 0)
        return fmi3OK;
    if (check_values_args(in, fn, valueReferences, nValueReferences, values, nValues, SA_T_BOOLEAN, "Boolean") != fmi3OK)
        return fmi3Error;
    for (i = 0; i < nValueReferences; ++i) {
        const sa_var *v = sa_var_at_base(valueReferences[i]);
        unsigned e;
        for (e = 0; e < v->size; ++e) {
            int b;
            if (sa_get_boolean(in, fn, v->vr + e, &b) != SA_OK)
                return fmi3Error;
            values[k++] = b ? fmi3True : fmi3False;
        }
    }
    return fmi3OK;
}

fmi3Status fmi3SetBoolean(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                          size_t nValueReferences, const fmi3Boolean values[], size_t nValues)
{
    BEGIN(fmi3SetBoolean);
    (void)values; (void)nValues;
    if (nValueReferences == 0)
        return fmi3OK;
    NONNULL(valueReferences, "valueReferences[]");
    return (fmi3Status)sa_check_set_boolean(in, fn, valueReferences[0]);
}

/* Types the model has no variables of. */
#define NO_VARIABLES_GET(Name, T)                                                              \
    fmi3Status fmi3Get##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, T values[], size_t nValues)             \
    {                                                                                          \
        BEGIN(fmi3Get##Name);                                                      \
        (void)values;                                                                          \
        (void)nValues;                                                                         \
        if (nValueReferences == 0)                                                             \
            return fmi3OK;                                                                     \
        NONNULL(valueReferences, "valueReferences[]");                                         \
        return (fmi3Status)sa_fail(in, "%s: unknown " #Name " value reference %u (the model has none)", \
                                   fn, valueReferences[0]);                                    \
    }
#define NO_VARIABLES_SET(Name, T)                                                              \
    fmi3Status fmi3Set##Name(fmi3Instance instance, const fmi3ValueReference valueReferences[], \
                             size_t nValueReferences, const T values[], size_t nValues)       \
    {                                                                                          \
        BEGIN(fmi3Set##Name);                                                      \
        (void)values;                                                                          \
        (void)nValues;                                                                         \
        if (nValueReferences == 0)                                                             \
            return fmi3OK;                                                                     \
        NONNULL(valueReferences, "valueReferences[]");                                         \
        return (fmi3Status)sa_fail(in, "%s: unknown " #Name " value reference %u (the model has none)", \
                                   fn, valueReferences[0]);                                    \
    }

NO_VARIABLES_GET(Float32, fmi3Float32)
NO_VARIABLES_GET(Int8, fmi3Int8)
NO_VARIABLES_GET(UInt8, fmi3UInt8)
NO_VARIABLES_GET(Int16, fmi3Int16)
NO_VARIABLES_GET(UInt16, fmi3UInt16)
NO_VARIABLES_GET(Int32, fmi3Int32)
NO_VARIABLES_GET(UInt32, fmi3UInt32)
NO_VARIABLES_GET(Int64, fmi3Int64)
NO_VARIABLES_GET(UInt64, fmi3UInt64)
NO_VARIABLES_GET(String, fmi3String)
NO_VARIABLES_SET(Float32, fmi3Float32)
NO_VARIABLES_SET(Int8, fmi3Int8)
NO_VARIABLES_SET(UInt8, fmi3UInt8)
NO_VARIABLES_SET(Int16, fmi3Int16)
NO_VARIABLES_SET(UInt16, fmi3UInt16)
NO_VARIABLES_SET(Int32, fmi3Int32)
NO_VARIABLES_SET(UInt32, fmi3UInt32)
NO_VARIABLES_SET(Int64, fmi3Int64)
NO_VARIABLES_SET(UInt64, fmi3UInt64)
NO_VARIABLES_SET(String, fmi3String)

fmi3Status fmi3GetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, size_t valueSizes[], fmi3Binary values[], size_t nValues)
{
    BEGIN(fmi3GetBinary);
    (void)valueSizes; (void)values; (void)nValues;
    if (nValueReferences == 0)
        return fmi3OK;
    NONNULL(valueReferences, "valueReferences[]");
    return (fmi3Status)sa_fail(in, "%s: unknown Binary value reference %u (the model has none)", fn,
                               valueReferences[0]);
}

fmi3Status fmi3SetBinary(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                         size_t nValueReferences, const size_t valueSizes[], const fmi3Binary values[],
                         size_t nValues)
{
    BEGIN(fmi3SetBinary);
    (void)valueSizes; (void)values; (void)nValues;
    if (nValueReferences == 0)
        return fmi3OK;
    NONNULL(valueReferences, "valueReferences[]");
    return (fmi3Status)sa_fail(in, "%s: unknown Binary value reference %u (the model has none)", fn,
                               valueReferences[0]);
}

fmi3Status fmi3GetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, fmi3Clock values[])
{
    (void)valueReferences; (void)nValueReferences; (void)values;
    NOT_PROVIDED("fmi3GetClock", "the model has no clocks");
}

fmi3Status fmi3SetClock(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                        size_t nValueReferences, const fmi3Clock values[])
{
    (void)valueReferences; (void)nValueReferences; (void)values;
    NOT_PROVIDED("fmi3SetClock", "the model has no clocks");
}

/* ---- dependencies --------------------------------------------------------- */

fmi3Status fmi3GetNumberOfVariableDependencies(fmi3Instance instance, fmi3ValueReference valueReference,
                                               size_t *nDependencies)
{
    (void)valueReference; (void)nDependencies;
    NOT_PROVIDED("fmi3GetNumberOfVariableDependencies", "providesPerElementDependencies = false");
}

fmi3Status fmi3GetVariableDependencies(fmi3Instance instance, fmi3ValueReference dependent,
                                       size_t elementIndicesOfDependent[], fmi3ValueReference independents[],
                                       size_t elementIndicesOfIndependents[],
                                       fmi3DependencyKind dependencyKinds[], size_t nDependencies)
{
    (void)dependent; (void)elementIndicesOfDependent; (void)independents;
    (void)elementIndicesOfIndependents; (void)dependencyKinds; (void)nDependencies;
    NOT_PROVIDED("fmi3GetVariableDependencies", "providesPerElementDependencies = false");
}

/* ---- FMU state ------------------------------------------------------------ */

static void *alloc3(void *ctx, size_t size)
{
    (void)ctx;
    return calloc(1, size);
}

static void free3(void *ctx, void *p)
{
    (void)ctx;
    free(p);
}

fmi3Status fmi3GetFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    BEGIN(fmi3GetFMUState);
    NONNULL(FMUState, "FMUState");
    return (fmi3Status)sa_state_get(in, fn, FMUState, alloc3, NULL);
}

fmi3Status fmi3SetFMUState(fmi3Instance instance, fmi3FMUState FMUState)
{
    BEGIN(fmi3SetFMUState);
    NONNULL(FMUState, "FMUState");
    return (fmi3Status)sa_state_set(in, fn, FMUState);
}

fmi3Status fmi3FreeFMUState(fmi3Instance instance, fmi3FMUState *FMUState)
{
    BEGIN(fmi3FreeFMUState);
    NONNULL(FMUState, "FMUState");
    sa_state_free(FMUState, free3, NULL);
    return fmi3OK;
}

fmi3Status fmi3SerializedFMUStateSize(fmi3Instance instance, fmi3FMUState FMUState, size_t *size)
{
    BEGIN(fmi3SerializedFMUStateSize);
    NONNULL(FMUState, "FMUState");
    NONNULL(size, "size");
    *size = sa_serialized_size();
    return fmi3OK;
}

fmi3Status fmi3SerializeFMUState(fmi3Instance instance, fmi3FMUState FMUState, fmi3Byte serializedState[],
                                 size_t size)
{
    BEGIN(fmi3SerializeFMUState);
    NONNULL(FMUState, "FMUState");
    return (fmi3Status)sa_serialize(in, fn, (const sa_snapshot *)FMUState, serializedState, size);
}

fmi3Status fmi3DeserializeFMUState(fmi3Instance instance, const fmi3Byte serializedState[], size_t size,
                                   fmi3FMUState *FMUState)
{
    BEGIN(fmi3DeserializeFMUState);
    NONNULL(FMUState, "FMUState");
    return (fmi3Status)sa_state_deserialize(in, fn, (const unsigned char *)serializedState, size,
                                            FMUState, alloc3, NULL);
}

/* ---- directional and adjoint derivatives ------------------------------- */

/* Validates FMI 3.0 unknowns (outputs, der(q)) and knowns (q, q_cmd) and
 * returns the number of their scalar elements in *nu, *nk. */
static fmi3Status check_derivative_refs(sa_instance *in, const char *fn, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                        size_t *nu, size_t *nk)
{
    size_t i;
    *nu = *nk = 0;
    if (nUnknowns > 0 && !unknowns)
        return (fmi3Status)sa_fail(in, "%s: argument unknowns[] = NULL", fn);
    if (nKnowns > 0 && !knowns)
        return (fmi3Status)sa_fail(in, "%s: argument knowns[] = NULL", fn);
    for (i = 0; i < nUnknowns; ++i) {
        const sa_var *v = sa_var_at_base(unknowns[i]);
        if (!v || !sa_is_unknown(unknowns[i]))
            return (fmi3Status)sa_fail(in, "%s: unknowns[%u] = %u (%s) is not an output or a state derivative",
                                       fn, (unsigned)i, unknowns[i], v ? v->name : "no such variable");
        *nu += v->size;
    }
    for (i = 0; i < nKnowns; ++i) {
        const sa_var *v = sa_var_at_base(knowns[i]);
        if (!v || !sa_is_known(knowns[i]))
            return (fmi3Status)sa_fail(in, "%s: knowns[%u] = %u (%s) is not the state q or the input q_cmd",
                                       fn, (unsigned)i, knowns[i], v ? v->name : "no such variable");
        *nk += v->size;
    }
    return fmi3OK;
}

fmi3Status fmi3GetDirectionalDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                        size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                        const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                        size_t nSensitivity)
{
    double dseed[SOFTARM_N_FLOAT64] = {0}, out[SOFTARM_N_FLOAT64];
    size_t nu, nk, i, k;
    BEGIN(fmi3GetDirectionalDerivative);
    if (check_derivative_refs(in, fn, unknowns, nUnknowns, knowns, nKnowns, &nu, &nk) != fmi3OK)
        return fmi3Error;
    if (nSeed != nk || nSensitivity != nu)
        return (fmi3Status)sa_fail(in, "%s: nSeed = %u and nSensitivity = %u, but the knowns have %u and the "
                                       "unknowns %u elements", fn, (unsigned)nSeed, (unsigned)nSensitivity,
                                   (unsigned)nk, (unsigned)nu);
    if (nu == 0)
        return fmi3OK;
    NONNULL(sensitivity, "sensitivity[]");
    if (nk > 0)
        NONNULL(seed, "seed[]");
    for (i = 0, k = 0; i < nKnowns; ++i) {
        const sa_var *v = sa_var_at_base(knowns[i]);
        unsigned e;
        for (e = 0; e < v->size; ++e)
            dseed[v->vr + e] += seed[k++];
    }
    if (sa_dirder_all(in, fn, dseed, out) != SA_OK)
        return fmi3Error;
    for (i = 0, k = 0; i < nUnknowns; ++i) {
        const sa_var *v = sa_var_at_base(unknowns[i]);
        unsigned e;
        for (e = 0; e < v->size; ++e)
            sensitivity[k++] = out[v->vr + e];
    }
    return fmi3OK;
}

fmi3Status fmi3GetAdjointDerivative(fmi3Instance instance, const fmi3ValueReference unknowns[],
                                    size_t nUnknowns, const fmi3ValueReference knowns[], size_t nKnowns,
                                    const fmi3Float64 seed[], size_t nSeed, fmi3Float64 sensitivity[],
                                    size_t nSensitivity)
{
    double out[SOFTARM_N_FLOAT64];
    size_t nu, nk, i, k;
    BEGIN(fmi3GetAdjointDerivative);
    if (check_derivative_refs(in, fn, unknowns, nUnknowns, knowns, nKnowns, &nu, &nk) != fmi3OK)
        return fmi3Error;
    if (nSeed != nu || nSensitivity != nk)
        return (fmi3Status)sa_fail(in, "%s: nSeed = %u and nSensitivity = %u, but the unknowns have %u and "
                                       "the knowns %u elements", fn, (unsigned)nSeed, (unsigned)nSensitivity,
                                   (unsigned)nu, (unsigned)nk);
    if (nk == 0)
        return fmi3OK;
    NONNULL(sensitivity, "sensitivity[]");
    if (nu > 0)
        NONNULL(seed, "seed[]");
    for (i = 0; i < nu; ++i)
        if (!isfinite(seed[i]))
            return (fmi3Status)sa_fail(in, "%s: seed[%u] = %g, but it must be finite", fn, (unsigned)i, seed[i]);
    /* sensitivity = J^T seed, one directional derivative per known element */
    for (i = 0, k = 0; i < nKnowns; ++i) {
        const sa_var *kv = sa_var_at_base(knowns[i]);
        unsigned e;
        for (e = 0; e < kv->size; ++e, ++k) {
            double dseed[SOFTARM_N_FLOAT64] = {0}, acc = 0.0;
            size_t a, m = 0;
            dseed[kv->vr + e] = 1.0;
            if (sa_dirder_all(in, fn, dseed, out) != SA_OK)
                return fmi3Error;
            for (a = 0; a < nUnknowns; ++a) {
                const sa_var *v = sa_var_at_base(unknowns[a]);
                unsigned b;
                for (b = 0; b < v->size; ++b)
                    acc += seed[m++] * out[v->vr + b];
            }
            if (!isfinite(acc))
                return (fmi3Status)sa_fail(in, "%s: sensitivity[%u] = %g, but it must be finite (the seed is "
                                               "too large for these derivatives)", fn, (unsigned)k, acc);
            sensitivity[k] = acc;
        }
    }
    return fmi3OK;
}

/* ---- configuration, clocks ---------------------------------------------- */

fmi3Status fmi3EnterConfigurationMode(fmi3Instance instance)
{
    NOT_PROVIDED("fmi3EnterConfigurationMode", "the model has no structural parameters");
}

fmi3Status fmi3ExitConfigurationMode(fmi3Instance instance)
{
    NOT_PROVIDED("fmi3ExitConfigurationMode", "the model has no structural parameters");
}

fmi3Status fmi3GetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, fmi3Float64 intervals[],
                                  fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals; (void)qualifiers;
    NOT_PROVIDED("fmi3GetIntervalDecimal", "the model has no clocks");
}

fmi3Status fmi3GetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[],
                                   fmi3IntervalQualifier qualifiers[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    (void)qualifiers;
    NOT_PROVIDED("fmi3GetIntervalFraction", "the model has no clocks");
}

fmi3Status fmi3GetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    NOT_PROVIDED("fmi3GetShiftDecimal", "the model has no clocks");
}

fmi3Status fmi3GetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, fmi3UInt64 counters[], fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    NOT_PROVIDED("fmi3GetShiftFraction", "the model has no clocks");
}

fmi3Status fmi3SetIntervalDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                  size_t nValueReferences, const fmi3Float64 intervals[])
{
    (void)valueReferences; (void)nValueReferences; (void)intervals;
    NOT_PROVIDED("fmi3SetIntervalDecimal", "the model has no clocks");
}

fmi3Status fmi3SetIntervalFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                   size_t nValueReferences, const fmi3UInt64 counters[],
                                   const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    NOT_PROVIDED("fmi3SetIntervalFraction", "the model has no clocks");
}

fmi3Status fmi3SetShiftDecimal(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                               size_t nValueReferences, const fmi3Float64 shifts[])
{
    (void)valueReferences; (void)nValueReferences; (void)shifts;
    NOT_PROVIDED("fmi3SetShiftDecimal", "the model has no clocks");
}

fmi3Status fmi3SetShiftFraction(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                size_t nValueReferences, const fmi3UInt64 counters[],
                                const fmi3UInt64 resolutions[])
{
    (void)valueReferences; (void)nValueReferences; (void)counters; (void)resolutions;
    NOT_PROVIDED("fmi3SetShiftFraction", "the model has no clocks");
}

fmi3Status fmi3EvaluateDiscreteStates(fmi3Instance instance)
{
    BEGIN(fmi3EvaluateDiscreteStates);
    return fmi3OK; /* no discrete states, no clocks */
}

fmi3Status fmi3UpdateDiscreteStates(fmi3Instance instance, fmi3Boolean *discreteStatesNeedUpdate,
                                    fmi3Boolean *terminateSimulation,
                                    fmi3Boolean *nominalsOfContinuousStatesChanged,
                                    fmi3Boolean *valuesOfContinuousStatesChanged,
                                    fmi3Boolean *nextEventTimeDefined, fmi3Float64 *nextEventTime)
{
    int defined;
    double next;
    BEGIN(fmi3UpdateDiscreteStates);
    if (sa_new_discrete_states(in, fn, &defined, &next) != SA_OK)
        return fmi3Error;
    if (discreteStatesNeedUpdate)
        *discreteStatesNeedUpdate = fmi3False;
    if (terminateSimulation)
        *terminateSimulation = fmi3False;
    if (nominalsOfContinuousStatesChanged)
        *nominalsOfContinuousStatesChanged = fmi3False;
    if (valuesOfContinuousStatesChanged)
        *valuesOfContinuousStatesChanged = fmi3False;
    if (nextEventTimeDefined)
        *nextEventTimeDefined = defined ? fmi3True : fmi3False;
    if (nextEventTime)
        *nextEventTime = next;
    return fmi3OK;
}

/* ---- Model Exchange ----------------------------------------------------- */

fmi3Status fmi3EnterContinuousTimeMode(fmi3Instance instance)
{
    BEGIN(fmi3EnterContinuousTimeMode);
    REQUIRE(SA_MODEL_EXCHANGE);
    return (fmi3Status)sa_enter_continuous_mode(in, fn);
}

fmi3Status fmi3CompletedIntegratorStep(fmi3Instance instance, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                                       fmi3Boolean *enterEventMode, fmi3Boolean *terminateSimulation)
{
    BEGIN(fmi3CompletedIntegratorStep);
    REQUIRE(SA_MODEL_EXCHANGE);
    (void)noSetFMUStatePriorToCurrentPoint;
    NONNULL(enterEventMode, "enterEventMode");
    NONNULL(terminateSimulation, "terminateSimulation");
    *enterEventMode = sa_completed_integrator_step(in) ? fmi3True : fmi3False;
    *terminateSimulation = fmi3False;
    return fmi3OK;
}

fmi3Status fmi3SetTime(fmi3Instance instance, fmi3Float64 time)
{
    BEGIN(fmi3SetTime);
    REQUIRE(SA_MODEL_EXCHANGE);
    return (fmi3Status)sa_set_time(in, fn, time);
}

fmi3Status fmi3SetContinuousStates(fmi3Instance instance, const fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    BEGIN(fmi3SetContinuousStates);
    REQUIRE(SA_MODEL_EXCHANGE);
    return (fmi3Status)sa_set_states(in, fn, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetContinuousStateDerivatives(fmi3Instance instance, fmi3Float64 derivatives[],
                                             size_t nContinuousStates)
{
    BEGIN(fmi3GetContinuousStateDerivatives);
    REQUIRE(SA_MODEL_EXCHANGE);
    return (fmi3Status)sa_get_derivatives(in, fn, derivatives, nContinuousStates);
}

fmi3Status fmi3GetEventIndicators(fmi3Instance instance, fmi3Float64 eventIndicators[], size_t nEventIndicators)
{
    BEGIN(fmi3GetEventIndicators);
    REQUIRE(SA_MODEL_EXCHANGE);
    (void)eventIndicators;
    if (nEventIndicators != 0)
        return (fmi3Status)sa_fail(in, "%s: nEventIndicators = %u, but the model has none", fn,
                                   (unsigned)nEventIndicators);
    return fmi3OK;
}

fmi3Status fmi3GetContinuousStates(fmi3Instance instance, fmi3Float64 continuousStates[],
                                   size_t nContinuousStates)
{
    BEGIN(fmi3GetContinuousStates);
    REQUIRE(SA_MODEL_EXCHANGE);
    return (fmi3Status)sa_get_states(in, fn, continuousStates, nContinuousStates);
}

fmi3Status fmi3GetNominalsOfContinuousStates(fmi3Instance instance, fmi3Float64 nominals[],
                                             size_t nContinuousStates)
{
    BEGIN(fmi3GetNominalsOfContinuousStates);
    REQUIRE(SA_MODEL_EXCHANGE);
    return (fmi3Status)sa_get_nominals(in, fn, nominals, nContinuousStates);
}

fmi3Status fmi3GetNumberOfEventIndicators(fmi3Instance instance, size_t *nEventIndicators)
{
    BEGIN(fmi3GetNumberOfEventIndicators);
    NONNULL(nEventIndicators, "nEventIndicators");
    *nEventIndicators = 0;
    return fmi3OK;
}

fmi3Status fmi3GetNumberOfContinuousStates(fmi3Instance instance, size_t *nContinuousStates)
{
    BEGIN(fmi3GetNumberOfContinuousStates);
    NONNULL(nContinuousStates, "nContinuousStates");
    *nContinuousStates = (in->cfg.type == SA_MODEL_EXCHANGE) ? SA_NQ : 0;
    return fmi3OK;
}

/* ---- Co-Simulation ------------------------------------------------------ */

fmi3Status fmi3EnterStepMode(fmi3Instance instance)
{
    BEGIN(fmi3EnterStepMode);
    REQUIRE(SA_CO_SIMULATION);
    in->s.mode = SA_STEP_MODE;
    return fmi3OK;
}

fmi3Status fmi3GetOutputDerivatives(fmi3Instance instance, const fmi3ValueReference valueReferences[],
                                    size_t nValueReferences, const fmi3Int32 orders[], fmi3Float64 values[],
                                    size_t nValues)
{
    (void)valueReferences; (void)nValueReferences; (void)orders; (void)values; (void)nValues;
    NOT_PROVIDED("fmi3GetOutputDerivatives", "maxOutputDerivativeOrder = 0");
}

fmi3Status fmi3DoStep(fmi3Instance instance, fmi3Float64 currentCommunicationPoint,
                      fmi3Float64 communicationStepSize, fmi3Boolean noSetFMUStatePriorToCurrentPoint,
                      fmi3Boolean *eventHandlingNeeded, fmi3Boolean *terminateSimulation,
                      fmi3Boolean *earlyReturn, fmi3Float64 *lastSuccessfulTime)
{
    fmi3Status st;
    BEGIN(fmi3DoStep);
    REQUIRE(SA_CO_SIMULATION);
    (void)noSetFMUStatePriorToCurrentPoint;
    st = (fmi3Status)sa_do_step(in, fn, currentCommunicationPoint, communicationStepSize);
    if (eventHandlingNeeded)
        *eventHandlingNeeded = fmi3False;
    if (terminateSimulation)
        *terminateSimulation = fmi3False;
    if (earlyReturn)
        *earlyReturn = fmi3False;
    if (lastSuccessfulTime)
        *lastSuccessfulTime = in->s.time;
    return st;
}

fmi3Status fmi3ActivateModelPartition(fmi3Instance instance, fmi3ValueReference clockReference,
                                      fmi3Float64 activationTime)
{
    (void)clockReference; (void)activationTime;
    NOT_PROVIDED("fmi3ActivateModelPartition", "Scheduled Execution");
}
