/*
 * fmu_instance.c - FMI-version-neutral glue of the SoftArm FMU (see
 * fmu_instance.h).  No FMI header is included here.
 */
#include "fmu_instance.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

/* The generated header must agree with the physics' array sizes. */
typedef char sa_assert_nq[(SOFTARM_N_STATES == SA_NQ && SOFTARM_SIZE_q == SA_NQ
                           && SOFTARM_SIZE_q_cmd == SA_NQ && SOFTARM_SIZE_der_q == SA_NQ
                           && SOFTARM_SIZE_tau == SA_NQ && SOFTARM_SIZE_rate_max == SA_NQ
                           && SOFTARM_SIZE_q_min == SA_NQ && SOFTARM_SIZE_q_max == SA_NQ
                           && SOFTARM_SIZE_saturated == SA_NQ) ? 1 : -1];
typedef char sa_assert_kin[(SOFTARM_SIZE_J == 3 * SA_NQ && SOFTARM_N_BODY == SA_NBODY
                            && SOFTARM_SIZE_body == 3 * SA_NBODY && SOFTARM_SIZE_x_tip == 3
                            && SOFTARM_SIZE_t_tip == 3) ? 1 : -1];

#define VALID_KIN 1u
#define VALID_DER 2u

/* ------------------------------------------------------------------------ */
/* Variable table                                                            */
/* ------------------------------------------------------------------------ */

static const sa_var VARS[] = {
    {"time", SOFTARM_VR_time, 1, SA_T_FLOAT64, SA_C_INDEPENDENT, SA_V_CONTINUOUS},
#define SA_X(cident, name, vr, size, T, C, V) {name, vr, size, SA_T_##T, SA_C_##C, SA_V_##V},
    SOFTARM_VARIABLES(SA_X)
#undef SA_X
};
#define N_VARS (sizeof VARS / sizeof VARS[0])

const sa_var *sa_var_containing(unsigned vr, unsigned *elem)
{
    size_t i;
    for (i = 0; i < N_VARS; ++i) {
        if (vr >= VARS[i].vr && vr - VARS[i].vr < VARS[i].size) {
            if (elem)
                *elem = vr - VARS[i].vr;
            return &VARS[i];
        }
    }
    return NULL;
}

const sa_var *sa_var_at_base(unsigned vr)
{
    size_t i;
    for (i = 0; i < N_VARS; ++i)
        if (VARS[i].vr == vr)
            return &VARS[i];
    return NULL;
}

void sa_var_element_name(const sa_var *v, unsigned elem, char *buf, size_t n)
{
    unsigned cols = 0;
    if (!v) {
        snprintf(buf, n, "?");
        return;
    }
    if (v->vr == SOFTARM_VR_J && v->type == SA_T_FLOAT64)
        cols = SA_NQ;
    else if (v->vr == SOFTARM_VR_body && v->type == SA_T_FLOAT64)
        cols = 3;
    if (v->size == 1)
        snprintf(buf, n, "%s", v->name);
    else if (v->vr == SOFTARM_VR_der_q && v->type == SA_T_FLOAT64)
        snprintf(buf, n, "der(q[%u])", elem + 1);
    else if (cols)
        snprintf(buf, n, "%s[%u,%u]", v->name, elem / cols + 1, elem % cols + 1);
    else
        snprintf(buf, n, "%s[%u]", v->name, elem + 1);
}

/* ------------------------------------------------------------------------ */
/* Storage <-> physics                                                       */
/* ------------------------------------------------------------------------ */

static void load_params(const double *real, sa_params *p)
{
    p->r = real[SOFTARM_VR_r];
    p->E = real[SOFTARM_VR_E];
    p->p0 = real[SOFTARM_VR_p0];
    p->l0 = real[SOFTARM_VR_l0];
    memcpy(p->tau, real + SOFTARM_VR_tau, sizeof p->tau);
    memcpy(p->rate_max, real + SOFTARM_VR_rate_max, sizeof p->rate_max);
    memcpy(p->q_min, real + SOFTARM_VR_q_min, sizeof p->q_min);
    memcpy(p->q_max, real + SOFTARM_VR_q_max, sizeof p->q_max);
}

static void store_kin(double *real, const sa_kin *k)
{
    int c, j;
    real[SOFTARM_VR_kappa] = k->kappa;
    real[SOFTARM_VR_phi] = k->phi;
    real[SOFTARM_VR_length] = k->length;
    for (c = 0; c < 3; ++c) {
        real[SOFTARM_VR_x_tip + c] = k->x_tip[c];
        real[SOFTARM_VR_t_tip + c] = k->t_tip[c];
        for (j = 0; j < SA_NQ; ++j)
            real[SOFTARM_VR_J + c * SA_NQ + j] = k->J[c][j];
    }
    for (j = 0; j < SA_NBODY; ++j)
        for (c = 0; c < 3; ++c)
            real[SOFTARM_VR_body + 3 * j + c] = k->body[j][c];
}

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

/* ------------------------------------------------------------------------ */
/* Instance, logging, state machine                                          */
/* ------------------------------------------------------------------------ */

void sa_instance_init(sa_instance *in, int fmi_version, sa_interface type, const char *name,
                      int logging_on, sa_emit_fn emit, void *host)
{
    memset(in, 0, sizeof *in);
    in->fmi_version = fmi_version;
    in->emit = emit;
    in->host = host;
    in->log_events = logging_on ? 1 : 0;
    in->log_warnings = 1;
    in->log_errors = 1; /* errors are always logged unless switched off */
    snprintf(in->name, sizeof in->name, "%s", name ? name : "");
    in->s.magic = SA_STATE_MAGIC;
    in->s.version = SA_STATE_VERSION;
    in->s.size = (uint32_t)sizeof(sa_snapshot);
    in->s.fmi_version = (uint32_t)fmi_version;
    in->s.interface_type = (uint32_t)type;
    sa_instance_reset(in);
}

void sa_instance_reset(sa_instance *in)
{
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

static void vlog(sa_instance *in, sa_status st, const char *cat, const char *fmt, va_list ap)
{
    char buf[1024];
    if (!in->emit)
        return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    in->emit(in->host, st, cat, buf);
}

void sa_log_event(sa_instance *in, const char *fmt, ...)
{
    va_list ap;
    if (!in->log_events)
        return;
    va_start(ap, fmt);
    vlog(in, SA_OK, SA_LOG_EVENTS, fmt, ap);
    va_end(ap);
}

void sa_log_warning(sa_instance *in, const char *fmt, ...)
{
    va_list ap;
    if (!in->log_warnings)
        return;
    va_start(ap, fmt);
    vlog(in, SA_WARNING, SA_LOG_WARNING, fmt, ap);
    va_end(ap);
}

sa_status sa_fail(sa_instance *in, const char *fmt, ...)
{
    va_list ap;
    if (in->log_errors) {
        va_start(ap, fmt);
        vlog(in, SA_ERROR, SA_LOG_ERROR, fmt, ap);
        va_end(ap);
    }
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
    if (in->s.interface_type == (uint32_t)t)
        return 1;
    sa_fail(in, "%s: Illegal call sequence: a %s function called on a %s instance", fn,
            t == SA_MODEL_EXCHANGE ? "Model Exchange" : "Co-Simulation",
            t == SA_MODEL_EXCHANGE ? "Co-Simulation" : "Model Exchange");
    return 0;
}

/* ------------------------------------------------------------------------ */
/* Life cycle                                                                */
/* ------------------------------------------------------------------------ */

sa_status sa_enter_init(sa_instance *in, const char *fn, double start_time)
{
    char t[40];
    if (!isfinite(start_time)) {
        sa_format_double(start_time, t, sizeof t);
        return sa_fail(in, "%s: startTime = %s must be finite", fn, t);
    }
    in->s.time = start_time;
    in->s.mode = SA_INIT_MODE;
    in->s.valid = 0;
    sa_log_event(in, "%s: InitializationMode at t = %g", fn, start_time);
    return SA_OK;
}

sa_status sa_exit_init(sa_instance *in, const char *fn)
{
    sa_params p;
    char msg[512];
    load_params(in->s.real, &p);
    if (sa_check_params(&p, msg, sizeof msg) || sa_check_start(&p, in->s.real + SOFTARM_VR_q, msg, sizeof msg))
        return sa_fail(in, "%s: %s", fn, msg);
    if (in->s.interface_type == SA_MODEL_EXCHANGE && sa_check_model_exchange(&p, msg, sizeof msg))
        return sa_fail(in, "%s: %s", fn, msg);
    in->s.valid = 0;
    in->s.stepped = 0;
    sa_update(in);
    if (in->s.interface_type == SA_MODEL_EXCHANGE || in->s.event_mode_used)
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

/* ME switching horizon: a rate limit that ends within this time [s] counts
 * as ended (see sa_actuator_pattern). */
static double switch_horizon(double t) { return 1e-9 * (1.0 + fabs(t)); }

static void store_saturated(sa_snapshot *s, const int sat[SA_NQ])
{
    int j;
    for (j = 0; j < SA_NQ; ++j)
        s->boolean[SOFTARM_VR_saturated - SOFTARM_VR_BOOLEAN0 + j] = sat[j] ? 1u : 0u;
}

void sa_update(sa_instance *in)
{
    sa_snapshot *s = &in->s;
    sa_params p;
    if ((s->valid & (VALID_KIN | VALID_DER)) == (VALID_KIN | VALID_DER))
        return;
    load_params(s->real, &p);
    if (!(s->valid & VALID_KIN)) {
        sa_kin k;
        sa_kinematics(&p, s->real + SOFTARM_VR_q, &k);
        store_kin(s->real, &k);
        s->valid |= VALID_KIN;
    }
    if (!(s->valid & VALID_DER)) {
        const double *q = s->real + SOFTARM_VR_q, *u = s->real + SOFTARM_VR_q_cmd;
        int sat[SA_NQ], store = 0;
        sa_actuator_derivative(&p, q, u, s->real + SOFTARM_VR_der_q, sat);
        if (s->interface_type == SA_MODEL_EXCHANGE) {
            /* ME: saturated is a discrete variable; it changes only in
             * Initialization and Event Mode, frozen in Continuous-Time Mode
             * (step and time events bring the importer to Event Mode). */
            if (s->mode & (SA_INIT_MODE | SA_EVENT_MODE)) {
                (void)sa_actuator_pattern(&p, q, u, switch_horizon(s->time), sat);
                store = 1;
            }
        } else {
            /* CS: saturated describes the last step; before the first step
             * it describes the current point. */
            store = !s->stepped;
        }
        if (store)
            store_saturated(s, sat);
        s->valid |= VALID_DER;
    }
}

static const sa_var *float64_var(sa_instance *in, unsigned vr, unsigned *elem)
{
    const sa_var *v = sa_var_containing(vr, elem);
    if (!v || v->type != SA_T_FLOAT64 || (vr == SOFTARM_VR_time && in->fmi_version < 3))
        return NULL;
    return v;
}

sa_status sa_get_float64(sa_instance *in, const char *fn, unsigned vr, double *v)
{
    unsigned elem;
    if (!float64_var(in, vr, &elem))
        return sa_fail(in, "%s: unknown Float64 value reference %u", fn, vr);
    if (vr == SOFTARM_VR_time) {
        *v = in->s.time;
        return SA_OK;
    }
    sa_update(in);
    *v = in->s.real[vr];
    return SA_OK;
}

/* May var be set in the current mode?  el names what is set (an element,
 * or the whole variable for FMI 3.0); detail is appended to the messages of
 * variables that may be set only before exiting Initialization Mode. */
static sa_status check_access(sa_instance *in, const char *fn, const sa_var *var, const char *el,
                              unsigned vr, const char *detail)
{
    const unsigned before_init = SA_INSTANTIATED | SA_INIT_MODE;
    switch (var->causality) {
    case SA_C_INDEPENDENT:
        return sa_fail(in, "%s: the independent variable time cannot be set", fn);
    case SA_C_PARAMETER:
        if (var->variability == SA_V_FIXED && !(in->s.mode & before_init))
            return sa_fail(in, "%s: fixed parameter %s (value reference %u) cannot be set in %s, "
                           "only before exiting InitializationMode%s", fn, el, vr, sa_mode_name(in->s.mode),
                           detail);
        return SA_OK;
    case SA_C_INPUT:
        if (!(in->s.mode & (before_init | SA_EVENT_MODE | SA_CONT_MODE | SA_STEP_MODE)))
            return sa_fail(in, "%s: input %s cannot be set in %s", fn, el, sa_mode_name(in->s.mode));
        return SA_OK;
    case SA_C_OUTPUT:
        if (var->vr == SOFTARM_VR_q) {
            if (!(in->s.mode & before_init))
                return sa_fail(in, "%s: the start value of state %s cannot be set in %s, only before "
                               "exiting InitializationMode%s%s", fn, el, sa_mode_name(in->s.mode),
                               in->s.interface_type == SA_MODEL_EXCHANGE
                                   ? " (use SetContinuousStates)" : "", detail);
            return SA_OK;
        }
        return sa_fail(in, "%s: %s (value reference %u) is a calculated output and cannot be set", fn, el, vr);
    default:
        return sa_fail(in, "%s: %s (value reference %u) is calculated and cannot be set", fn, el, vr);
    }
}

sa_status sa_check_set_float64(sa_instance *in, const char *fn, unsigned vr, double v)
{
    unsigned elem;
    char el[64], msg[512];
    const sa_var *var = float64_var(in, vr, &elem);
    if (!var)
        return sa_fail(in, "%s: unknown Float64 value reference %u", fn, vr);
    sa_var_element_name(var, elem, el, sizeof el);
    if (check_access(in, fn, var, el, vr, "") != SA_OK)
        return SA_ERROR;
    if (sa_check_value(var->name, var->size > 1 ? elem + 1 : 0, v, msg, sizeof msg))
        return sa_fail(in, "%s: %s (value not stored)", fn, msg);
    return SA_OK;
}

sa_status sa_check_set_float64_array(sa_instance *in, const char *fn, const sa_var *var,
                                     const double values[])
{
    char el[64], detail[256], a[40], b[40], msg[512];
    unsigned e;
    if (var->size == 1 || var->vr == SOFTARM_VR_time)
        return sa_check_set_float64(in, fn, var->vr, values[0]);
    /* for a variable that can no longer be set: which element the importer
     * actually tried to change (the whole array is transferred) */
    for (e = 0; e < var->size; ++e)
        if (!(values[e] == in->s.real[var->vr + e]))
            break;
    if (e < var->size) {
        sa_var_element_name(var, e, el, sizeof el);
        sa_format_double(values[e], a, sizeof a);
        sa_format_double(in->s.real[var->vr + e], b, sizeof b);
        snprintf(detail, sizeof detail, "; the first element that differs is %s = %s (current value %s)", el, a, b);
    } else {
        snprintf(detail, sizeof detail, "; all %u values equal the current ones", var->size);
    }
    if (check_access(in, fn, var, var->name, var->vr, detail) != SA_OK)
        return SA_ERROR;
    for (e = 0; e < var->size; ++e)
        if (sa_check_value(var->name, e + 1, values[e], msg, sizeof msg))
            return sa_fail(in, "%s: %s (value not stored)", fn, msg);
    return SA_OK;
}

void sa_store_float64(sa_instance *in, unsigned vr, double v)
{
    if (vr >= SOFTARM_N_FLOAT64 || vr == SOFTARM_VR_time)
        return;
    in->s.real[vr] = v;
    if (vr >= SOFTARM_VR_q_cmd && vr < SOFTARM_VR_q_cmd + SA_NQ)
        in->s.valid &= ~VALID_DER;
    else
        in->s.valid = 0;
}

sa_status sa_get_boolean(sa_instance *in, const char *fn, unsigned vr, int *v)
{
    unsigned elem;
    const sa_var *var = sa_var_containing(vr, &elem);
    if (!var || var->type != SA_T_BOOLEAN)
        return sa_fail(in, "%s: unknown Boolean value reference %u", fn, vr);
    sa_update(in);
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
    int sat[SA_NQ], j;
    char a[40], b[40];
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
    load_params(s->real, &p);
    sa_actuator_step(&p, s->real + SOFTARM_VR_q, s->real + SOFTARM_VR_q_cmd, h,
                     s->real + SOFTARM_VR_q, sat);
    for (j = 0; j < SA_NQ; ++j)
        s->boolean[SOFTARM_VR_saturated - SOFTARM_VR_BOOLEAN0 + j] = sat[j] ? 1u : 0u;
    s->stepped = 1;
    s->time = t + h;
    s->valid = 0;
    return SA_OK;
}

/* ------------------------------------------------------------------------ */
/* Model exchange                                                            */
/* ------------------------------------------------------------------------ */

static sa_status check_nx(sa_instance *in, const char *fn, const void *x, size_t nx)
{
    if (nx != SA_NQ)
        return sa_fail(in, "%s: nx = %u, but the model has %d continuous states", fn, (unsigned)nx, SA_NQ);
    if (!x)
        return sa_fail(in, "%s: array argument = NULL", fn);
    return SA_OK;
}

sa_status sa_set_time(sa_instance *in, const char *fn, double t)
{
    char a[40];
    if (!isfinite(t)) {
        sa_format_double(t, a, sizeof a);
        return sa_fail(in, "%s: time = %s must be finite", fn, a);
    }
    in->s.time = t;
    return SA_OK;
}

sa_status sa_set_states(sa_instance *in, const char *fn, const double x[], size_t nx)
{
    size_t j;
    char msg[256];
    if (check_nx(in, fn, x, nx) != SA_OK)
        return SA_ERROR;
    for (j = 0; j < SA_NQ; ++j)
        if (sa_check_value("q", j + 1, x[j], msg, sizeof msg))
            return sa_fail(in, "%s: state %s (value not stored)", fn, msg);
    memcpy(in->s.real + SOFTARM_VR_q, x, SA_NQ * sizeof(double));
    in->s.valid = 0;
    return SA_OK;
}

sa_status sa_get_states(sa_instance *in, const char *fn, double x[], size_t nx)
{
    if (check_nx(in, fn, x, nx) != SA_OK)
        return SA_ERROR;
    memcpy(x, in->s.real + SOFTARM_VR_q, SA_NQ * sizeof(double));
    return SA_OK;
}

sa_status sa_get_derivatives(sa_instance *in, const char *fn, double dx[], size_t nx)
{
    if (check_nx(in, fn, dx, nx) != SA_OK)
        return SA_ERROR;
    sa_update(in);
    memcpy(dx, in->s.real + SOFTARM_VR_der_q, SA_NQ * sizeof(double));
    return SA_OK;
}

sa_status sa_get_nominals(sa_instance *in, const char *fn, double x[], size_t nx)
{
    size_t j;
    if (check_nx(in, fn, x, nx) != SA_OK)
        return SA_ERROR;
    for (j = 0; j < SA_NQ; ++j) {
        const double a = fabs(in->s.real[SOFTARM_VR_q_min + j]);
        const double b = fabs(in->s.real[SOFTARM_VR_q_max + j]);
        const double m = a > b ? a : b;
        x[j] = (isfinite(m) && m > 0.0) ? m : 1.0;
    }
    return SA_OK;
}

void sa_enter_event_mode(sa_instance *in)
{
    in->s.mode = SA_EVENT_MODE;
    in->s.valid &= ~VALID_DER; /* the discrete variables are re-evaluated here */
}

void sa_new_discrete_states(sa_instance *in, int *next_time_defined, double *next_time)
{
    sa_params p;
    double left;
    sa_update(in);
    *next_time_defined = 0;
    *next_time = 0.0;
    if (in->s.interface_type != SA_MODEL_EXCHANGE)
        return;
    load_params(in->s.real, &p);
    left = sa_actuator_pattern(&p, in->s.real + SOFTARM_VR_q, in->s.real + SOFTARM_VR_q_cmd,
                               switch_horizon(in->s.time), NULL);
    if (left < HUGE_VAL) {
        /* time event: the first rate-limited ramp ends (inputs held constant) */
        *next_time_defined = 1;
        *next_time = in->s.time + left;
    }
}

void sa_enter_continuous_mode(sa_instance *in)
{
    sa_update(in); /* discrete variables final for the values set in Event Mode */
    in->s.mode = SA_CONT_MODE;
}

int sa_completed_integrator_step(sa_instance *in)
{
    sa_params p;
    int sat[SA_NQ], j;
    load_params(in->s.real, &p);
    (void)sa_actuator_pattern(&p, in->s.real + SOFTARM_VR_q, in->s.real + SOFTARM_VR_q_cmd,
                              switch_horizon(in->s.time), sat);
    for (j = 0; j < SA_NQ; ++j)
        if ((sat[j] ? 1u : 0u) != in->s.boolean[SOFTARM_VR_saturated - SOFTARM_VR_BOOLEAN0 + j])
            return 1; /* step event: the pattern at the current point differs */
    return 0;
}

/* ------------------------------------------------------------------------ */
/* Directional derivatives                                                   */
/* ------------------------------------------------------------------------ */

int sa_is_known(unsigned vr)
{
    return (vr >= SOFTARM_VR_q && vr < SOFTARM_VR_q + SA_NQ)
        || (vr >= SOFTARM_VR_q_cmd && vr < SOFTARM_VR_q_cmd + SA_NQ);
}

int sa_is_unknown(unsigned vr)
{
    const sa_var *v = sa_var_containing(vr, NULL);
    return v && v->type == SA_T_FLOAT64
        && (v->causality == SA_C_OUTPUT || v->causality == SA_C_LOCAL);
}

void sa_dirder_all(sa_instance *in, const double dq[SA_NQ], const double du[SA_NQ],
                   double out[SOFTARM_N_FLOAT64])
{
    sa_params p;
    sa_kin dk;
    const double *q = in->s.real + SOFTARM_VR_q;
    load_params(in->s.real, &p);
    memset(out, 0, SOFTARM_N_FLOAT64 * sizeof(double));
    sa_kinematics_dir(&p, q, dq, &dk);
    store_kin(out, &dk);
    memcpy(out + SOFTARM_VR_q, dq, SA_NQ * sizeof(double));
    sa_actuator_derivative_dir(&p, q, in->s.real + SOFTARM_VR_q_cmd, dq, du, out + SOFTARM_VR_der_q);
}

/* ------------------------------------------------------------------------ */
/* FMU state                                                                 */
/* ------------------------------------------------------------------------ */

void sa_snapshot_take(const sa_instance *in, sa_snapshot *dst)
{
    memcpy(dst, &in->s, sizeof *dst);
}

static int single_mode(uint32_t m) { return m != 0 && (m & (m - 1)) == 0 && (m & ~SA_ANY_MODE) == 0; }

sa_status sa_snapshot_check(sa_instance *in, const char *fn, const sa_snapshot *s)
{
    sa_params p;
    char msg[512];
    size_t j;
    if (!s)
        return sa_fail(in, "%s: FMU state = NULL", fn);
    if (s->magic != SA_STATE_MAGIC || s->version != SA_STATE_VERSION || s->size != sizeof(sa_snapshot))
        return sa_fail(in, "%s: not a SoftArm FMU state (magic 0x%08lx, version %lu, size %lu; expected "
                       "0x%08lx, %lu, %lu)", fn, (unsigned long)s->magic, (unsigned long)s->version,
                       (unsigned long)s->size, (unsigned long)SA_STATE_MAGIC,
                       (unsigned long)SA_STATE_VERSION, (unsigned long)sizeof(sa_snapshot));
    if (s->fmi_version != (uint32_t)in->fmi_version)
        return sa_fail(in, "%s: FMU state of an FMI %lu instance given to an FMI %d instance", fn,
                       (unsigned long)s->fmi_version, in->fmi_version);
    if (s->interface_type != in->s.interface_type)
        return sa_fail(in, "%s: FMU state of a %s instance given to a %s instance", fn,
                       s->interface_type == SA_MODEL_EXCHANGE ? "Model Exchange" : "Co-Simulation",
                       in->s.interface_type == SA_MODEL_EXCHANGE ? "Model Exchange" : "Co-Simulation");
    if (!single_mode(s->mode) || s->event_mode_used > 1 || s->valid > 3 || s->stepped > 1
        || s->reserved != 0 || !isfinite(s->time))
        return sa_fail(in, "%s: corrupted FMU state (bad mode or flags)", fn);
    for (j = 0; j < SOFTARM_N_BOOLEAN; ++j)
        if (s->boolean[j] > 1)
            return sa_fail(in, "%s: corrupted FMU state (Boolean value %lu)", fn, (unsigned long)s->boolean[j]);
    load_params(s->real, &p);
    if (sa_check_value("r", 0, p.r, msg, sizeof msg) || sa_check_value("E", 0, p.E, msg, sizeof msg)
        || sa_check_value("p0", 0, p.p0, msg, sizeof msg) || sa_check_value("l0", 0, p.l0, msg, sizeof msg))
        return sa_fail(in, "%s: corrupted FMU state: %s", fn, msg);
    for (j = 0; j < SA_NQ; ++j) {
        if (sa_check_value("tau", j + 1, p.tau[j], msg, sizeof msg)
            || sa_check_value("rate_max", j + 1, p.rate_max[j], msg, sizeof msg)
            || sa_check_value("q_min", j + 1, p.q_min[j], msg, sizeof msg)
            || sa_check_value("q_max", j + 1, p.q_max[j], msg, sizeof msg)
            || sa_check_value("q", j + 1, s->real[SOFTARM_VR_q + j], msg, sizeof msg)
            || sa_check_value("q_cmd", j + 1, s->real[SOFTARM_VR_q_cmd + j], msg, sizeof msg))
            return sa_fail(in, "%s: corrupted FMU state: %s", fn, msg);
    }
    if (!(s->mode & (SA_INSTANTIATED | SA_INIT_MODE | SA_ERROR_MODE))) {
        if (sa_check_params(&p, msg, sizeof msg)
            || (s->interface_type == SA_MODEL_EXCHANGE && sa_check_model_exchange(&p, msg, sizeof msg)))
            return sa_fail(in, "%s: corrupted FMU state: %s", fn, msg);
    }
    return SA_OK;
}

void sa_snapshot_restore(sa_instance *in, const sa_snapshot *s)
{
    memcpy(&in->s, s, sizeof in->s);
    in->s.valid = 0; /* recompute cached outputs from the restored state */
    sa_log_event(in, "FMU state restored: t = %g, %s", in->s.time, sa_mode_name(in->s.mode));
}

size_t sa_serialized_size(void) { return sizeof(sa_snapshot); }

sa_status sa_serialize(sa_instance *in, const char *fn, const sa_snapshot *s, unsigned char *bytes,
                       size_t size)
{
    if (!bytes)
        return sa_fail(in, "%s: serializedState = NULL", fn);
    if (size != sizeof(sa_snapshot))
        return sa_fail(in, "%s: size = %lu, expected %lu (from SerializedFMUstateSize)", fn,
                       (unsigned long)size, (unsigned long)sizeof(sa_snapshot));
    if (sa_snapshot_check(in, fn, s) != SA_OK)
        return SA_ERROR;
    memcpy(bytes, s, sizeof *s);
    return SA_OK;
}

sa_status sa_deserialize(sa_instance *in, const char *fn, const unsigned char *bytes, size_t size,
                         sa_snapshot *dst)
{
    sa_snapshot tmp;
    if (!bytes)
        return sa_fail(in, "%s: serializedState = NULL", fn);
    if (size != sizeof(sa_snapshot))
        return sa_fail(in, "%s: size = %lu, but a serialised SoftArm state has %lu bytes", fn,
                       (unsigned long)size, (unsigned long)sizeof(sa_snapshot));
    memcpy(&tmp, bytes, sizeof tmp);
    if (sa_snapshot_check(in, fn, &tmp) != SA_OK)
        return SA_ERROR;
    memcpy(dst, &tmp, sizeof tmp);
    return SA_OK;
}
