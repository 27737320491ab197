/*
 * fmu_instance.h - the FMI-version-neutral glue of the SoftArm FMU, generic
 * over the model's variables (model_vars.h) and physics (model.h):
 *
 *   fmu_instance.c  flat value storage indexed by value reference, the
 *                   call-sequence state machine, logging, life cycle, get
 *                   and set, the co-simulation step;
 *   fmu_me.c        Model Exchange: continuous states, their derivatives,
 *                   events; directional derivatives;
 *   fmu_state.c     the pointer-free FMU state: get/set, checks,
 *                   serialisation.
 *
 * fmi2Functions.c and fmi3Functions.c adapt this to the two APIs; none of
 * these units includes an FMI header.  No global mutable state.
 */
#ifndef SOFTARM_FMU_INSTANCE_H
#define SOFTARM_FMU_INSTANCE_H

#include <stddef.h>
#include <stdint.h>

#include "fmu_modes.h"
#include "model.h"
#include "model_vars.h"
#include "vr.h"

/* Same numbering as fmi2Status and fmi3Status. */
typedef enum { SA_OK = 0, SA_WARNING = 1, SA_DISCARD = 2, SA_ERROR = 3, SA_FATAL = 4 } sa_status;

/* Same numbering as fmi2Type. */
typedef enum { SA_MODEL_EXCHANGE = 0, SA_CO_SIMULATION = 1 } sa_interface;

/* Log categories (declare these in the model description). */
#define SA_LOG_EVENTS "logEvents"
#define SA_LOG_WARNING "logStatusWarning"
#define SA_LOG_ERROR "logStatusError"

/* ---- instance ---------------------------------------------------------- */

#define SA_STATE_MAGIC 0x4D464153u /* "SAFM" little-endian */
#define SA_STATE_VERSION 1u

/* Bits of sa_snapshot.valid: which cached values are up to date. */
#define SA_VALID_KIN 1u /* the configuration outputs (depend on q, parameters) */
#define SA_VALID_DER 2u /* der(q) and saturated (depend on q_cmd too) */
#define SA_VALID_DEFERRED 4u /* the deferred outputs (SA_VAR_DEFERRED: depend on q,
                                parameters; computed at their first read) */
#define SA_VALID_ALL (SA_VALID_KIN | SA_VALID_DER | SA_VALID_DEFERRED)

/* Everything fmiGetFMUState saves: plain data, no pointers.  The instance's
 * configuration (FMI version, interface type, eventModeUsed) is recorded so
 * that a state can be checked against the receiving instance, but it is
 * never restored: it belongs to the instance, not to its state. */
typedef struct {
    uint32_t magic;           /* SA_STATE_MAGIC */
    uint32_t version;         /* SA_STATE_VERSION */
    uint32_t size;            /* sizeof(sa_snapshot) */
    uint32_t fmi_version;     /* 2 or 3 (configuration, checked) */
    uint32_t interface_type;  /* sa_interface (configuration, checked) */
    uint32_t mode;            /* one SA_*_MODE flag */
    uint32_t event_mode_used; /* FMI 3 CS: importer uses event mode (configuration, checked) */
    uint32_t valid;           /* SA_VALID_* */
    uint32_t stepped;         /* CS: a doStep has been taken since init */
    uint32_t reserved;
    double time;
    double real[SOFTARM_N_FLOAT64];      /* index = value reference */
    uint32_t boolean[SOFTARM_N_BOOLEAN]; /* index = vr - SOFTARM_VR_BOOLEAN0 */
} sa_snapshot;

typedef void (*sa_emit_fn)(void *host, sa_status status, const char *category,
                           const char *message);

/* Fixed at instantiation, kept by Reset and SetFMUState. */
typedef struct {
    int fmi_version;          /* 2 or 3 */
    sa_interface type;
    int event_mode_used;      /* FMI 3.0 Co-Simulation */
} sa_config;

typedef struct {
    sa_snapshot s;
    sa_config cfg;
    sa_point pt;      /* the model at the current point (cache, see s.valid) */
    const sa_var *last_var; /* the variable of the last Float64 value reference looked up (a hint:
                               an array's elements come one after another) */
    sa_emit_fn emit;  /* NULL: no logging */
    void *host;       /* passed to emit */
    int log_events, log_warnings, log_errors;
    char name[128];   /* instance name (truncated) */
} sa_instance;

void sa_instance_init(sa_instance *in, const sa_config *cfg, const char *name, int logging_on,
                      sa_emit_fn emit, void *host);
/* Start values, mode Instantiated, time 0 (configuration and logging
 * settings kept). */
void sa_instance_reset(sa_instance *in);

const char *sa_mode_name(unsigned mode);
const char *sa_interface_name(uint32_t type);

/* Logging. sa_fail logs an error, moves to the Error mode and returns
 * SA_ERROR. */
void sa_log_event(sa_instance *in, const char *fmt, ...);
void sa_log_warning(sa_instance *in, const char *fmt, ...);
sa_status sa_fail(sa_instance *in, const char *fmt, ...);
sa_status sa_set_debug_logging(sa_instance *in, const char *fn, int on, size_t n,
                               const char *const categories[]);

/* SA_OK if v is finite; otherwise the logged error "fn: what = v must be
 * finite". */
sa_status sa_require_finite(sa_instance *in, const char *fn, const char *what, double v);

/* 1 if the current mode is in mask; otherwise logs "fn: Illegal call
 * sequence ...", moves to Error and returns 0. */
int sa_allowed(sa_instance *in, unsigned mask, const char *fn);
/* 1 if the instance is of interface type t; otherwise as sa_allowed. */
int sa_require_interface(sa_instance *in, sa_interface t, const char *fn);

/* Life cycle. */
sa_status sa_enter_init(sa_instance *in, const char *fn, double start_time);
sa_status sa_exit_init(sa_instance *in, const char *fn);
sa_status sa_terminate(sa_instance *in);

/* Values.  Elements are addressed by their scalar value reference. */
sa_status sa_get_float64(sa_instance *in, const char *fn, unsigned vr, double *v);
/* Validates a set without storing (value rules, causality/variability vs
 * mode); SA_OK or the error (already logged, mode Error). */
sa_status sa_check_set_float64(sa_instance *in, const char *fn, unsigned vr, double v);
/* FMI 3.0: the same for a set of the whole variable var (var->size values):
 * messages about when var may be set name the variable (e.g. "tau"), and,
 * where it can no longer be set, the first element that differs from its
 * current value; value rules name the offending element ("tau[3]"). */
sa_status sa_check_set_float64_array(sa_instance *in, const char *fn, const sa_var *var,
                                     const double values[]);
void sa_store_float64(sa_instance *in, unsigned vr, double v);
sa_status sa_get_boolean(sa_instance *in, const char *fn, unsigned vr, int *v);
sa_status sa_check_set_boolean(sa_instance *in, const char *fn, unsigned vr);
/* Recompute the cached calculated values if inputs, states or parameters
 * changed (all but the deferred ones, SA_VAR_DEFERRED, which
 * sa_get_float64 computes at their first read after a change).  SA_OK, or,
 * if a calculated value is not finite, the logged error naming it (the cache
 * then stays invalid, so that every later read is refused the same way): no
 * output is ever returned non-finite. */
sa_status sa_update(sa_instance *in, const char *fn);

/* Co-simulation. */
sa_status sa_do_step(sa_instance *in, const char *fn, double t, double h);

/* ---- for the glue units ------------------------------------------------- */

/* ME switching horizon at time t: a rate limit that ends within this time
 * [s] counts as ended (see sa_actuator_pattern). */
double sa_switch_horizon(double t);
void sa_store_saturated(sa_snapshot *s, const int sat[SA_NQ]);
/* The model's parameters, states and inputs from the storage of s. */
void sa_load(const sa_snapshot *s, sa_params *p, const double **q, const double **u);

/* ---- Model Exchange (fmu_me.c) ----------------------------------------- */

sa_status sa_set_time(sa_instance *in, const char *fn, double t);
sa_status sa_set_states(sa_instance *in, const char *fn, const double x[], size_t nx);
sa_status sa_get_states(sa_instance *in, const char *fn, double x[], size_t nx);
sa_status sa_get_derivatives(sa_instance *in, const char *fn, double dx[], size_t nx);
sa_status sa_get_nominals(sa_instance *in, const char *fn, double x[], size_t nx);
/* Events.  In Model Exchange, saturated is a discrete variable: evaluated
 * at the current point in Initialization and Event Mode only, frozen in
 * Continuous-Time Mode.  sa_enter_event_mode: mode Event (from
 * Continuous-Time Mode, or Step Mode of an FMI 3.0 CS instance with event
 * mode); sa_new_discrete_states: the event iteration (one pass suffices), in
 * ME with the next time event (the end of the first rate-limited ramp at
 * constant inputs; an Error if that time is not finite);
 * sa_enter_continuous_mode: final discrete values, mode Continuous-Time;
 * sa_completed_integrator_step: 1 (step event) if the pattern at the current
 * point differs from the stored one. */
void sa_enter_event_mode(sa_instance *in);
sa_status sa_new_discrete_states(sa_instance *in, const char *fn, int *next_time_defined,
                                 double *next_time);
sa_status sa_enter_continuous_mode(sa_instance *in, const char *fn);
int sa_completed_integrator_step(sa_instance *in);

/* Directional derivatives.  Knowns: the elements of the states and the
 * Float64 inputs; unknowns: the elements of the calculated Float64
 * variables (outputs, der(q)).  sa_dirder_all fills out[vr] for every
 * Float64 VR (0 for non-unknowns) along seed[vr] (index = value reference;
 * 0 at all but the knowns); an Error naming the element if a seed or a
 * derivative is not finite. */
int sa_is_known(unsigned vr);
int sa_is_unknown(unsigned vr);
sa_status sa_dirder_all(sa_instance *in, const char *fn, const double seed[SOFTARM_N_FLOAT64],
                        double out[SOFTARM_N_FLOAT64]);

/* ---- FMU state (fmu_state.c) ------------------------------------------- */

typedef void *(*sa_alloc_fn)(void *ctx, size_t size); /* zeroed memory or NULL */
typedef void (*sa_free_fn)(void *ctx, void *p);

/* The FMI functions on FMU states (an FMU state is a sa_snapshot):
 * sa_state_get saves the instance into *state (an existing state of this
 * FMU, overwritten, or NULL: a new one from alloc); sa_state_set checks and
 * restores; sa_state_free releases *state (if not NULL) and sets it to
 * NULL; sa_state_deserialize checks bytes and stores them as *state (as
 * sa_state_get). */
sa_status sa_state_get(sa_instance *in, const char *fn, void **state, sa_alloc_fn alloc, void *ctx);
sa_status sa_state_set(sa_instance *in, const char *fn, const void *state);
void sa_state_free(void **state, sa_free_fn release, void *ctx);
sa_status sa_state_deserialize(sa_instance *in, const char *fn, const unsigned char *bytes, size_t size,
                               void **state, sa_alloc_fn alloc, void *ctx);

void sa_snapshot_take(const sa_instance *in, sa_snapshot *dst);
/* Checks a snapshot (header, the receiver's configuration, modes,
 * parameter values) before it is used; SA_OK or the logged error. */
sa_status sa_snapshot_check(sa_instance *in, const char *fn, const sa_snapshot *s);
/* Restores the state part (the configuration stays the receiver's). */
void sa_snapshot_restore(sa_instance *in, const sa_snapshot *s);
/* Serialised form: the snapshot bytes (its header: magic, version, size). */
size_t sa_serialized_size(void);
sa_status sa_serialize(sa_instance *in, const char *fn, const sa_snapshot *s,
                       unsigned char *bytes, size_t size);
sa_status sa_deserialize(sa_instance *in, const char *fn, const unsigned char *bytes,
                         size_t size, sa_snapshot *dst);

#endif /* SOFTARM_FMU_INSTANCE_H */
