/*
 * fmu_instance.c - generic FMU glue (see fmu_instance.h): storage by value
 * reference, state machine, logging, life cycle, get/set, the co-simulation
 * step.  It knows the variables only through the table of model_vars.h.
 * No FMI header is included here.
 */
#include "fmu_instance.h"
#include "format.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

/* Start values of the Float64 storage, indexed by value reference: the only
 * source of defaults (Table 1, docs/model.md#kinematics and #actuator-dynamics), generated into vr.h from
 * softarm_fmu/variables.py.  The size check catches a table of the wrong
 * length (C would zero-fill a short one silently). */
static const double START_FLOAT64[] = SOFTARM_START_FLOAT64;
typedef char sa_assert_start[(sizeof START_FLOAT64 / sizeof START_FLOAT64[0] == SOFTARM_N_FLOAT64) ? 1 : -1];

static void set_start_values(sa_snapshot *s)
{
    memcpy(s->real, START_FLOAT64, sizeof s->real);
    memset(s->boolean, 0, sizeof s->boolean);
    s->real[SOFTARM_VR_time] = 0.0;
}

void sa_load(const sa_snapshot *s, sa_params *p, const double **q, const double **u)
{
    sa_load_params(s->real, p);
    if (q)
        *q = s->real + SA_VR_STATES;
    if (u)
        *u = s->real + SA_VR_INPUTS;
}

/* ------------------------------------------------------------------------ */
/* Instance, logging, state machine                                          */
/* ------------------------------------------------------------------------ */

void sa_instance_init(sa_instance *in, const sa_config *cfg, const char *name, int logging_on,
                      sa_emit_fn emit, void *host)
{
    memset(in, 0, sizeof *in);
    in->cfg = *cfg;
    in->cfg.event_mode_used = cfg->event_mode_used ? 1 : 0;
    in->emit = emit;
    in->host = host;
    in->log_events = logging_on ? 1 : 0;
    in->log_warnings = 1;
    in->log_errors = 1; /* errors are always logged unless switched off */
    snprintf(in->name, sizeof in->name, "%s", name ? name : "");
    in->s.magic = SA_STATE_MAGIC;
    in->s.version = SA_STATE_VERSION;
    in->s.size = (uint32_t)sizeof(sa_snapshot);
    sa_instance_reset(in);
}

void sa_instance_reset(sa_instance *in)
{
    in->s.fmi_version = (uint32_t)in->cfg.fmi_version;
    in->s.interface_type = (uint32_t)in->cfg.type;
    in->s.event_mode_used = (uint32_t)in->cfg.event_mode_used;
    in->s.mode = SA_INSTANTIATED;
    in->s.valid = 0;
    in->s.stepped = 0;
    in->s.time = 0.0;
    set_start_values(&in->s);
}

const char *sa_mode_name(unsigned mode)
{
    switch (mode) {
    case SA_INSTANTIATED: return "Instantiated";
    case SA_INIT_MODE: return "InitializationMode";
    case SA_EVENT_MODE: return "EventMode";
    case SA_CONT_MODE: return "ContinuousTimeMode";
    case SA_STEP_MODE: return "StepMode";
    case SA_TERMINATED: return "Terminated";
    case SA_ERROR_MODE: return "Error";
    default: return "?";
    }
}

const char *sa_interface_name(uint32_t type)
{
    return type == SA_MODEL_EXCHANGE ? "Model Exchange" : "Co-Simulation";
}

static void vlog(sa_instance *in, int enabled, sa_status st, const char *cat, const char *fmt, va_list ap)
{
    char buf[1024];
    if (!enabled || !in->emit)
        return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    in->emit(in->host, st, cat, buf);
}

void sa_log_event(sa_instance *in, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(in, in->log_events, SA_OK, SA_LOG_EVENTS, fmt, ap);
    va_end(ap);
}

void sa_log_warning(sa_instance *in, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(in, in->log_warnings, SA_WARNING, SA_LOG_WARNING, fmt, ap);
    va_end(ap);
}

sa_status sa_fail(sa_instance *in, const char *fmt, ...)
{
    va_list ap;
    va_start(ap, fmt);
    vlog(in, in->log_errors, SA_ERROR, SA_LOG_ERROR, fmt, ap);
    va_end(ap);
    in->s.mode = SA_ERROR_MODE;
    return SA_ERROR;
}

sa_status sa_set_debug_logging(sa_instance *in, const char *fn, int on, size_t n,
                               const char *const categories[])
{
    size_t i;
    sa_status st = SA_OK;
    on = on ? 1 : 0;
    if (n == 0) {
        in->log_events = in->log_warnings = in->log_errors = on;
        return SA_OK;
    }
    if (!categories)
        return sa_fail(in, "%s: categories = NULL with nCategories = %u", fn, (unsigned)n);
    for (i = 0; i < n; ++i) {
        const char *c = categories[i];
        if (!c)
            return sa_fail(in, "%s: categories[%u] = NULL", fn, (unsigned)i);
        if (strcmp(c, SA_LOG_EVENTS) == 0)
            in->log_events = on;
        else if (strcmp(c, SA_LOG_WARNING) == 0)
            in->log_warnings = on;
        else if (strcmp(c, SA_LOG_ERROR) == 0)
            in->log_errors = on;
        else {
            int w = in->log_warnings;
            in->log_warnings = 1;
            sa_log_warning(in, "%s: unknown log category \"%s\" ignored (known: " SA_LOG_EVENTS
                           ", " SA_LOG_WARNING ", " SA_LOG_ERROR ")", fn, c);
            in->log_warnings = w;
            st = SA_WARNING;
        }
    }
    return st;
}

int sa_allowed(sa_instance *in, unsigned mask, const char *fn)
{
    if (in->s.mode & mask)
        return 1;
    sa_fail(in, "%s: Illegal call sequence: not allowed in %s", fn, sa_mode_name(in->s.mode));
    return 0;
}

int sa_require_interface(sa_instance *in, sa_interface t, const char *fn)
{
    if (in->cfg.type == t)
        return 1;
    sa_fail(in, "%s: Illegal call sequence: a %s function called on a %s instance", fn,
            sa_interface_name(t), sa_interface_name(in->cfg.type));
    return 0;
}

/* ------------------------------------------------------------------------ */
/* Life cycle                                                                */
/* ------------------------------------------------------------------------ */

sa_status sa_require_finite(sa_instance *in, const char *fn, const char *what, double v)
{
    char a[40];
    if (isfinite(v))
        return SA_OK;
    sa_format_double(v, a, sizeof a);
    return sa_fail(in, "%s: %s = %s must be finite", fn, what, a);
}

sa_status sa_enter_init(sa_instance *in, const char *fn, double start_time)
{
    if (sa_require_finite(in, fn, "startTime", start_time) != SA_OK)
        return SA_ERROR;
    in->s.time = start_time;
    in->s.mode = SA_INIT_MODE;
    in->s.valid = 0;
    sa_log_event(in, "%s: InitializationMode at t = %g", fn, start_time);
    return SA_OK;
}

sa_status sa_exit_init(sa_instance *in, const char *fn)
{
    sa_params p;
    const double *q;
    char msg[512];
    sa_load(&in->s, &p, &q, NULL);
    if (sa_check_params(&p, msg, sizeof msg) || sa_check_start(&p, q, msg, sizeof msg))
        return sa_fail(in, "%s: %s", fn, msg);
    if (in->cfg.type == SA_MODEL_EXCHANGE && sa_check_model_exchange(&p, msg, sizeof msg))
        return sa_fail(in, "%s: %s", fn, msg);
    in->s.valid = 0;
    in->s.stepped = 0;
    if (sa_update(in, fn) != SA_OK)
        return SA_ERROR;
    if (in->cfg.type == SA_MODEL_EXCHANGE || in->cfg.event_mode_used)
        in->s.mode = SA_EVENT_MODE;
    else
        in->s.mode = SA_STEP_MODE;
    sa_log_event(in, "%s: parameters valid, now in %s", fn, sa_mode_name(in->s.mode));
    return SA_OK;
}

sa_status sa_terminate(sa_instance *in)
{
    in->s.mode = SA_TERMINATED;
    sa_log_event(in, "terminated at t = %g", in->s.time);
    return SA_OK;
}

/* ------------------------------------------------------------------------ */
/* Values                                                                    */
/* ------------------------------------------------------------------------ */

double sa_switch_horizon(double t) { return 1e-9 * (1.0 + fabs(t)); }

void sa_store_saturated(sa_snapshot *s, const int sat[SA_NQ])
{
    int j;
    for (j = 0; j < SA_NQ; ++j)
        s->boolean[SA_VR_SATURATED - SOFTARM_VR_BOOLEAN0 + j] = sat[j] ? 1u : 0u;
}

/* The first non-finite calculated Float64 value of the set `which`
 * (SA_CALC_*), logged; SA_OK if none. */
static sa_status check_finite(sa_instance *in, const char *fn, unsigned which)
{
    size_t i;
    unsigned e;
    char el[64], val[40];
    for (i = 0; i < sa_var_count(); ++i) {
        const sa_var *v = sa_var_at(i);
        if (v->type != SA_T_FLOAT64 || !sa_var_calculated_in(v, which))
            continue;
        for (e = 0; e < v->size; ++e) {
            const double x = in->s.real[v->vr + e];
            if (isfinite(x))
                continue;
            sa_var_element_name(v, e, el, sizeof el);
            sa_format_double(x, val, sizeof val);
            in->s.valid = 0; /* recomputed, and refused again, at every later read */
            return sa_fail(in, "%s: %s = %s, but every output must be finite: the parameters, states and "
                           "inputs are outside the range the model can evaluate", fn, el, val);
        }
    }
    return SA_OK;
}

sa_status sa_update(sa_instance *in, const char *fn)
{
    sa_snapshot *s = &in->s;
    sa_params p;
    const double *q, *u;
    if ((s->valid & (SA_VALID_KIN | SA_VALID_DER)) == (SA_VALID_KIN | SA_VALID_DER))
        return SA_OK;
    sa_load(s, &p, &q, &u);
    memcpy(in->pt.q, q, sizeof in->pt.q);
    if (!(s->valid & SA_VALID_KIN)) {
        sa_kinematics(&p, q, &in->pt.kin);
        s->valid |= SA_VALID_KIN;
    }
    if (!(s->valid & SA_VALID_DER)) {
        int sat[SA_NQ], store = 0;
        sa_actuator_derivative(&p, q, u, in->pt.der, sat);
        if (in->cfg.type == SA_MODEL_EXCHANGE) {
            /* ME: saturated is a discrete variable; it changes only in
             * Initialization and Event Mode, frozen in Continuous-Time Mode
             * (step and time events bring the importer to Event Mode). */
            if (s->mode & (SA_INIT_MODE | SA_EVENT_MODE)) {
                (void)sa_actuator_pattern(&p, q, u, sa_switch_horizon(s->time), sat);
                store = 1;
            }
        } else {
            /* CS: saturated describes the last step; before the first step
             * it describes the current point. */
            store = !s->stepped;
        }
        if (store)
            sa_store_saturated(s, sat);
        s->valid |= SA_VALID_DER;
    }
    sa_store_calculated(&in->pt, s->real, SA_CALC_EAGER);
    return check_finite(in, fn, SA_CALC_EAGER);
}

/* The deferred calculated values, computed if q or a parameter changed since
 * they were last (sa_update first); SA_OK or the logged error (as
 * sa_update). */
static sa_status update_deferred(sa_instance *in, const char *fn)
{
    sa_snapshot *s = &in->s;
    sa_params p;
    const double *q;
    if (sa_update(in, fn) != SA_OK)
        return SA_ERROR;
    if (s->valid & SA_VALID_DEFERRED)
        return SA_OK;
    sa_load(s, &p, &q, NULL);
    sa_compute_deferred(&p, q, &in->pt);
    sa_store_calculated(&in->pt, s->real, SA_CALC_DEFERRED);
    if (check_finite(in, fn, SA_CALC_DEFERRED) != SA_OK)
        return SA_ERROR;
    s->valid |= SA_VALID_DEFERRED;
    return SA_OK;
}

static const sa_var *float64_var(sa_instance *in, unsigned vr, unsigned *elem)
{
    const sa_var *v = in->last_var;
    if (v && vr >= v->vr && vr - v->vr < v->size) /* the next element of the same array: no search */
        *elem = vr - v->vr;
    else
        in->last_var = v = sa_var_containing(vr, elem);
    if (!v || v->type != SA_T_FLOAT64 || (vr == SOFTARM_VR_time && in->cfg.fmi_version < 3))
        return NULL;
    return v;
}

sa_status sa_get_float64(sa_instance *in, const char *fn, unsigned vr, double *v)
{
    unsigned elem;
    const sa_var *var = float64_var(in, vr, &elem);
    if (!var)
        return sa_fail(in, "%s: unknown Float64 value reference %u", fn, vr);
    if (vr == SOFTARM_VR_time) {
        *v = in->s.time;
        return SA_OK;
    }
    if (var->get && ((var->flags & SA_VAR_DEFERRED) ? update_deferred(in, fn) : sa_update(in, fn)) != SA_OK)
        return SA_ERROR;
    *v = in->s.real[vr];
    return SA_OK;
}

/* The name of element elem of var, or of the whole variable (elem < 0), in buf (64 chars). */
static const char *what(const sa_var *var, int elem, char *buf)
{
    if (elem < 0)
        return var->name;
    sa_var_element_name(var, (unsigned)elem, buf, 64);
    return buf;
}

/* For an array that can no longer be set, which element the importer actually tried to change
 * (the whole array is transferred), for check_access's message. */
static const char *array_detail(const sa_instance *in, const sa_var *var, const double values[], char *detail,
                                size_t n)
{
    char el[64], a[40], b[40];
    unsigned e;
    for (e = 0; e < var->size; ++e)
        if (!(values[e] == in->s.real[var->vr + e]))
            break;
    if (e < var->size) {
        sa_var_element_name(var, e, el, sizeof el);
        sa_format_double(values[e], a, sizeof a);
        sa_format_double(in->s.real[var->vr + e], b, sizeof b);
        snprintf(detail, n, "; the first element that differs is %s = %s (current value %s)", el, a, b);
    } else {
        snprintf(detail, n, "; all %u values equal the current ones", var->size);
    }
    return detail;
}

/* May var be set in the current mode?  elem is the element set (-1: the whole variable, for
 * FMI 3.0); values (FMI 3.0 arrays, else NULL) are the values transferred, whose first
 * change is named in the messages of variables that may be set only before exiting
 * Initialization Mode.  Names and details are formatted only for a message: formatting them
 * for every value set cost more than the rest of the check. */
static sa_status check_access(sa_instance *in, const char *fn, const sa_var *var, int elem,
                              unsigned vr, const double *values)
{
    const unsigned before_init = SA_INSTANTIATED | SA_INIT_MODE;
    char el[64], buf[256];
#define DETAIL (values ? array_detail(in, var, values, buf, sizeof buf) : "")
    switch (var->causality) {
    case SA_C_INDEPENDENT:
        return sa_fail(in, "%s: the independent variable time cannot be set", fn);
    case SA_C_PARAMETER:
        if (var->variability == SA_V_FIXED && !(in->s.mode & before_init))
            return sa_fail(in, "%s: fixed parameter %s (value reference %u) cannot be set in %s, "
                           "only before exiting InitializationMode%s", fn, what(var, elem, el), vr,
                           sa_mode_name(in->s.mode), DETAIL);
        return SA_OK;
    case SA_C_INPUT:
        if (!(in->s.mode & (before_init | SA_EVENT_MODE | SA_CONT_MODE | SA_STEP_MODE)))
            return sa_fail(in, "%s: input %s cannot be set in %s", fn, what(var, elem, el), sa_mode_name(in->s.mode));
        return SA_OK;
    case SA_C_OUTPUT:
        if (var->flags & SA_VAR_STATE) {
            if (!(in->s.mode & before_init))
                return sa_fail(in, "%s: the start value of state %s cannot be set in %s, only before "
                               "exiting InitializationMode%s%s", fn, what(var, elem, el), sa_mode_name(in->s.mode),
                               in->cfg.type == SA_MODEL_EXCHANGE ? " (use SetContinuousStates)" : "",
                               DETAIL);
            return SA_OK;
        }
        return sa_fail(in, "%s: %s (value reference %u) is a calculated output and cannot be set", fn,
                       what(var, elem, el), vr);
    default:
        return sa_fail(in, "%s: %s (value reference %u) is calculated and cannot be set", fn, what(var, elem, el),
                       vr);
    }
#undef DETAIL
}

sa_status sa_check_set_float64(sa_instance *in, const char *fn, unsigned vr, double v)
{
    unsigned elem;
    char msg[512];
    const sa_var *var = float64_var(in, vr, &elem);
    if (!var)
        return sa_fail(in, "%s: unknown Float64 value reference %u", fn, vr);
    if (check_access(in, fn, var, (int)elem, vr, NULL) != SA_OK)
        return SA_ERROR;
    if (sa_check_value(var->name, var->size > 1 ? elem + 1 : 0, v, msg, sizeof msg))
        return sa_fail(in, "%s: %s (value not stored)", fn, msg);
    return SA_OK;
}

sa_status sa_check_set_float64_array(sa_instance *in, const char *fn, const sa_var *var,
                                     const double values[])
{
    char msg[512];
    unsigned e;
    if (var->size == 1 || var->vr == SOFTARM_VR_time)
        return sa_check_set_float64(in, fn, var->vr, values[0]);
    if (check_access(in, fn, var, -1, var->vr, values) != SA_OK)
        return SA_ERROR;
    for (e = 0; e < var->size; ++e)
        if (sa_check_value(var->name, e + 1, values[e], msg, sizeof msg))
            return sa_fail(in, "%s: %s (value not stored)", fn, msg);
    return SA_OK;
}

void sa_store_float64(sa_instance *in, unsigned vr, double v)
{
    const sa_var *var = sa_var_containing(vr, NULL);
    if (!var || var->type != SA_T_FLOAT64 || var->causality == SA_C_INDEPENDENT)
        return;
    in->s.real[vr] = v;
    if (var->causality == SA_C_INPUT)
        in->s.valid &= ~SA_VALID_DER; /* the configuration does not depend on the inputs */
    else
        in->s.valid = 0;
}

sa_status sa_get_boolean(sa_instance *in, const char *fn, unsigned vr, int *v)
{
    unsigned elem;
    const sa_var *var = sa_var_containing(vr, &elem);
    if (!var || var->type != SA_T_BOOLEAN)
        return sa_fail(in, "%s: unknown Boolean value reference %u", fn, vr);
    if (sa_update(in, fn) != SA_OK)
        return SA_ERROR;
    *v = in->s.boolean[vr - SOFTARM_VR_BOOLEAN0] ? 1 : 0;
    return SA_OK;
}

sa_status sa_check_set_boolean(sa_instance *in, const char *fn, unsigned vr)
{
    unsigned elem;
    char el[64];
    const sa_var *var = sa_var_containing(vr, &elem);
    if (!var || var->type != SA_T_BOOLEAN)
        return sa_fail(in, "%s: unknown Boolean value reference %u", fn, vr);
    sa_var_element_name(var, elem, el, sizeof el);
    return sa_fail(in, "%s: %s (value reference %u) is a calculated output and cannot be set", fn, el, vr);
}

/* ------------------------------------------------------------------------ */
/* Co-simulation                                                             */
/* ------------------------------------------------------------------------ */

sa_status sa_do_step(sa_instance *in, const char *fn, double t, double h)
{
    sa_snapshot *s = &in->s;
    sa_params p;
    double *q;
    const double *u;
    int sat[SA_NQ];
    char a[40], b[40], c[40];
    if (!isfinite(h) || h < 0.0) {
        sa_format_double(h, a, sizeof a);
        return sa_fail(in, "%s: communicationStepSize = %s must be finite and >= 0", fn, a);
    }
    if (!isfinite(t) || fabs(t - s->time) > 1e-9 * (1.0 + fabs(s->time))) {
        sa_format_double(t, a, sizeof a);
        sa_format_double(s->time, b, sizeof b);
        return sa_fail(in, "%s: currentCommunicationPoint = %s differs from the FMU's time %s", fn, a, b);
    }
    if (h == 0.0)
        return SA_OK;
    if (!isfinite(t + h)) {
        sa_format_double(t, a, sizeof a);
        sa_format_double(h, b, sizeof b);
        sa_format_double(t + h, c, sizeof c);
        return sa_fail(in, "%s: the time after the step, currentCommunicationPoint + communicationStepSize "
                       "= %s + %s = %s, must be finite (state unchanged)", fn, a, b, c);
    }
    sa_load(s, &p, NULL, &u);
    q = s->real + SA_VR_STATES;
    sa_actuator_step(&p, q, u, h, q, sat);
    sa_store_saturated(s, sat);
    s->stepped = 1;
    s->time = t + h;
    s->valid = 0;
    return sa_update(in, fn);
}
