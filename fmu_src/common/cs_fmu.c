/*
 * cs_fmu.c - FMI-version-neutral Co-Simulation glue (see cs_fmu.h).
 *
 * Values are checked at set time (every Float64 finite, then the model's own
 * check_float64 / check_int32) and, all together, by the model's exit_init
 * when initialisation ends.  Every message names the variable (element), e.g.
 *   fmi2ExitInitializationMode: K_v = -1 must be > 0
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "cs_fmu.h"

static const cs_var TIME_VAR = {"time", 0, 1, 0, 0, CS_T_FLOAT64, CS_C_INDEPENDENT};

const cs_var *cs_var_containing(const cs_model *m, unsigned vr, unsigned *elem)
{
    size_t i;
    if (vr == m->vr_time) {
        *elem = 0;
        return &TIME_VAR;
    }
    for (i = 0; i < m->n_vars; ++i)
        if (vr >= m->vars[i].vr && vr < m->vars[i].vr + m->vars[i].size) {
            *elem = vr - m->vars[i].vr;
            return &m->vars[i];
        }
    return NULL;
}

const cs_var *cs_var_at_base(const cs_model *m, unsigned vr)
{
    size_t i;
    if (vr == m->vr_time)
        return &TIME_VAR;
    for (i = 0; i < m->n_vars; ++i)
        if (m->vars[i].vr == vr)
            return &m->vars[i];
    return NULL;
}

int cs_type_of(const cs_model *m, unsigned vr)
{
    unsigned e;
    const cs_var *v = cs_var_containing(m, vr, &e);
    return v ? v->type : -1;
}

void cs_element_name(const cs_var *v, unsigned elem, char *buf, size_t n)
{
    if (v->rows == 0)
        snprintf(buf, n, "%s", v->name);
    else if (v->cols == 0)
        snprintf(buf, n, "%s[%u]", v->name, elem + 1);
    else
        snprintf(buf, n, "%s[%u,%u]", v->name, elem / v->cols + 1, elem % v->cols + 1);
}

/* ---------------------------------------------------------------- instance */

#define CS_ALIGN 16u
static size_t align_up(size_t n) { return (n + (CS_ALIGN - 1u)) / CS_ALIGN * CS_ALIGN; }

/* Layout of the block: header | f64 | i32 | b | data | var_of, each part 16-byte aligned. */
static size_t off_f64(size_t header) { return align_up(header); }
static size_t off_i32(const cs_model *m, size_t header) { return off_f64(header) + align_up(m->n_float64 * sizeof(double)); }
static size_t off_b(const cs_model *m, size_t header) { return off_i32(m, header) + align_up(m->n_int32 * sizeof(int)); }
static size_t off_data(const cs_model *m, size_t header) { return off_b(m, header) + align_up(m->n_boolean * sizeof(int)); }
static size_t off_var_of(const cs_model *m, size_t header)
{
    return off_data(m, header) + align_up(m->data_size ? m->data_size : 1u);
}

/* One past the largest value reference of the model's storage (time included). */
static unsigned vr_end(const cs_model *m)
{
    unsigned n = m->n_float64;
    if (m->vr_int32_0 + m->n_int32 > n)
        n = m->vr_int32_0 + m->n_int32;
    if (m->vr_boolean0 + m->n_boolean > n)
        n = m->vr_boolean0 + m->n_boolean;
    return n;
}

size_t cs_alloc_size(const cs_model *m, size_t header_size)
{
    return off_var_of(m, header_size) + align_up(vr_end(m) * sizeof(unsigned));
}

void cs_instance_init(cs_instance *in, const cs_model *m, void *block, size_t header_size, int fmi_version,
                      const char *name, cs_emit_fn emit, void *host)
{
    unsigned char *base = (unsigned char *)block;
    memset(in, 0, sizeof *in);
    in->model = m;
    in->f64 = (double *)(void *)(base + off_f64(header_size));
    in->i32 = (int *)(void *)(base + off_i32(m, header_size));
    in->b = (int *)(void *)(base + off_b(m, header_size));
    in->data = base + off_data(m, header_size);
    {
        /* the variable of every value reference, 1-based (0: none), so that each value transferred
         * finds its variable at once instead of by a search of the table */
        unsigned *var_of = (unsigned *)(void *)(base + off_var_of(m, header_size));
        unsigned n_vr = vr_end(m), e;
        size_t i;
        memset(var_of, 0, n_vr * sizeof *var_of);
        for (i = 0; i < m->n_vars; ++i)
            for (e = 0; e < m->vars[i].size; ++e)
                if (m->vars[i].vr + e < n_vr)
                    var_of[m->vars[i].vr + e] = (unsigned)i + 1u;
        in->var_of = var_of;
        in->n_vr = n_vr;
    }
    in->fmi_version = fmi_version;
    in->emit = emit;
    in->host = host;
    in->log_warnings = in->log_errors = 1;
    snprintf(in->name, sizeof in->name, "%s", name ? name : "?");
    cs_instance_reset(in);
}

void cs_instance_reset(cs_instance *in)
{
    const cs_model *m = in->model;
    memcpy(in->f64, m->start_float64, m->n_float64 * sizeof(double));
    if (m->n_int32)
        memcpy(in->i32, m->start_int32, m->n_int32 * sizeof(int));
    memset(in->b, 0, m->n_boolean * sizeof(int));
    memset(in->data, 0, m->data_size);
    if (m->reset)
        m->reset(in);
    in->mode = CS_INSTANTIATED;
    in->time = 0.0;
}

const char *cs_mode_name(unsigned mode)
{
    switch (mode) {
    case CS_INSTANTIATED: return "Instantiated";
    case CS_INIT_MODE: return "InitializationMode";
    case CS_STEP_MODE: return "StepMode";
    case CS_TERMINATED: return "Terminated";
    case CS_ERROR_MODE: return "Error";
    default: return "?";
    }
}

/* ---------------------------------------------------------------- logging */

static void vlog(cs_instance *in, cs_status st, const char *cat, const char *fmt, va_list ap)
{
    char buf[1024];
    if (!in->emit)
        return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    in->emit(in->host, st, cat, buf);
}

cs_status cs_fail(cs_instance *in, const char *fmt, ...)
{
    va_list ap;
    if (in->log_errors) {
        va_start(ap, fmt);
        vlog(in, CS_ERROR, CS_LOG_ERROR, fmt, ap);
        va_end(ap);
    }
    in->mode = CS_ERROR_MODE;
    return CS_ERROR;
}

void cs_warn(cs_instance *in, const char *fmt, ...)
{
    va_list ap;
    if (in->log_warnings) {
        va_start(ap, fmt);
        vlog(in, CS_WARNING, CS_LOG_WARNING, fmt, ap);
        va_end(ap);
    }
}

int cs_allowed(cs_instance *in, unsigned mask, const char *fn)
{
    if (in->mode & mask)
        return 1;
    cs_fail(in, "%s: Illegal call sequence: not allowed in %s", fn, cs_mode_name(in->mode));
    return 0;
}

cs_status cs_set_debug_logging(cs_instance *in, int on, size_t n, const char *const categories[])
{
    size_t i;
    if (n == 0) {
        in->log_warnings = in->log_errors = on ? 1 : 0;
        return CS_OK;
    }
    for (i = 0; i < n; ++i) {
        if (!categories || !categories[i])
            return cs_fail(in, "SetDebugLogging: category %u is NULL", (unsigned)i);
        if (strcmp(categories[i], CS_LOG_WARNING) == 0)
            in->log_warnings = on ? 1 : 0;
        else if (strcmp(categories[i], CS_LOG_ERROR) == 0)
            in->log_errors = on ? 1 : 0;
        else
            return cs_fail(in, "SetDebugLogging: unknown log category '%s' (known: %s, %s)", categories[i],
                           CS_LOG_WARNING, CS_LOG_ERROR);
    }
    return CS_OK;
}

/* ---------------------------------------------------------------- values */

static const cs_var *typed(cs_instance *in, const char *fn, unsigned vr, int type, unsigned *elem)
{
    static const char *const tn[] = {"Float64", "Int32", "Boolean"};
    const cs_var *v = NULL;
    if (vr == in->model->vr_time) {
        v = &TIME_VAR;
        *elem = 0;
    } else if (vr < in->n_vr && in->var_of[vr]) { /* cs_var_containing, from the instance's index */
        v = &in->model->vars[in->var_of[vr] - 1u];
        *elem = vr - v->vr;
    }
    if (!v) {
        cs_fail(in, "%s: unknown value reference %u", fn, vr);
        return NULL;
    }
    if (v->type != type) {
        cs_fail(in, "%s: value reference %u (%s) is %s, not %s", fn, vr, v->name, tn[v->type], tn[type]);
        return NULL;
    }
    return v;
}

#define MASK_GET (CS_INIT_MODE | CS_STEP_MODE | CS_TERMINATED | CS_ERROR_MODE)
#define MASK_SET (CS_INSTANTIATED | CS_INIT_MODE | CS_STEP_MODE)

/* Whether v may be set now (else logs and returns 0).  The element's name is formatted only for
 * the message: formatting it for every value set cost more than the rest of the call. */
static int settable(cs_instance *in, const char *fn, const cs_var *v, unsigned elem)
{
    char nm[64];
    if (v->causality == CS_C_PARAMETER) {
        if (in->mode & (CS_INSTANTIATED | CS_INIT_MODE))
            return 1;
        cs_element_name(v, elem, nm, sizeof nm);
        cs_fail(in, "%s: fixed parameter %s cannot be set in %s, only before exiting InitializationMode", fn, nm,
                cs_mode_name(in->mode));
        return 0;
    }
    if (v->causality == CS_C_INPUT) {
        if (in->mode & (CS_INSTANTIATED | CS_INIT_MODE | CS_STEP_MODE))
            return 1;
        cs_element_name(v, elem, nm, sizeof nm);
        cs_fail(in, "%s: input %s cannot be set in %s", fn, nm, cs_mode_name(in->mode));
        return 0;
    }
    cs_element_name(v, elem, nm, sizeof nm);
    cs_fail(in, "%s: %s is %s and cannot be set", fn, nm,
            v->causality == CS_C_OUTPUT ? "an output"
            : v->causality == CS_C_LOCAL ? "a local variable" : "the independent variable");
    return 0;
}

cs_status cs_get_float64(cs_instance *in, const char *fn, unsigned vr, double *v)
{
    unsigned e;
    const cs_var *var;
    if (!cs_allowed(in, MASK_GET, fn))
        return CS_ERROR;
    if (!(var = typed(in, fn, vr, CS_T_FLOAT64, &e)))
        return CS_ERROR;
    if (var == &TIME_VAR)
        *v = in->time;
    else if (!(in->model->get_float64 && in->model->get_float64(in, var, e, v)))
        *v = in->f64[vr];
    return CS_OK;
}

cs_status cs_set_float64(cs_instance *in, const char *fn, unsigned vr, double v)
{
    unsigned e;
    char nm[64];
    const cs_var *var;
    if (!cs_allowed(in, MASK_SET, fn))
        return CS_ERROR;
    if (!(var = typed(in, fn, vr, CS_T_FLOAT64, &e)) || !settable(in, fn, var, e))
        return CS_ERROR;
    if (!isfinite(v)) {
        cs_element_name(var, e, nm, sizeof nm);
        return cs_fail(in, "%s: %s = %g must be finite (value not stored)", fn, nm, v);
    }
    if (in->model->check_float64) {
        cs_element_name(var, e, nm, sizeof nm);
        if (in->model->check_float64(in, fn, var, e, nm, v) != CS_OK)
            return CS_ERROR;
    }
    in->f64[vr] = v;
    return CS_OK;
}

cs_status cs_get_int32(cs_instance *in, const char *fn, unsigned vr, int *v)
{
    unsigned e;
    if (!cs_allowed(in, MASK_GET, fn))
        return CS_ERROR;
    if (!typed(in, fn, vr, CS_T_INT32, &e))
        return CS_ERROR;
    *v = in->i32[vr - in->model->vr_int32_0];
    return CS_OK;
}

cs_status cs_set_int32(cs_instance *in, const char *fn, unsigned vr, int v)
{
    unsigned e;
    char nm[64];
    const cs_var *var;
    if (!cs_allowed(in, MASK_SET, fn))
        return CS_ERROR;
    if (!(var = typed(in, fn, vr, CS_T_INT32, &e)) || !settable(in, fn, var, e))
        return CS_ERROR;
    if (in->model->check_int32) {
        cs_element_name(var, e, nm, sizeof nm);
        if (in->model->check_int32(in, fn, var, e, nm, v) != CS_OK)
            return CS_ERROR;
    }
    in->i32[vr - in->model->vr_int32_0] = v;
    return CS_OK;
}

cs_status cs_get_boolean(cs_instance *in, const char *fn, unsigned vr, int *v)
{
    unsigned e;
    if (!cs_allowed(in, MASK_GET, fn))
        return CS_ERROR;
    if (!typed(in, fn, vr, CS_T_BOOLEAN, &e))
        return CS_ERROR;
    *v = in->b[vr - in->model->vr_boolean0];
    return CS_OK;
}

cs_status cs_set_boolean(cs_instance *in, const char *fn, unsigned vr, int v)
{
    unsigned e;
    const cs_var *var;
    if (!(var = typed(in, fn, vr, CS_T_BOOLEAN, &e)) || !settable(in, fn, var, e))
        return CS_ERROR;
    in->b[vr - in->model->vr_boolean0] = v ? 1 : 0;
    return CS_OK;
}

/* ---------------------------------------------------------------- life cycle */

cs_status cs_enter_init(cs_instance *in, const char *fn, double start_time)
{
    if (!cs_allowed(in, CS_INSTANTIATED, fn))
        return CS_ERROR;
    if (!isfinite(start_time))
        return cs_fail(in, "%s: startTime = %g must be finite", fn, start_time);
    in->time = start_time;
    in->mode = CS_INIT_MODE;
    return CS_OK;
}

cs_status cs_exit_init(cs_instance *in, const char *fn)
{
    if (!cs_allowed(in, CS_INIT_MODE, fn))
        return CS_ERROR;
    if (in->model->exit_init(in, fn) != CS_OK)
        return CS_ERROR;
    in->mode = CS_STEP_MODE;
    return CS_OK;
}

cs_status cs_do_step(cs_instance *in, const char *fn, double t, double h)
{
    if (!cs_allowed(in, CS_STEP_MODE, fn))
        return CS_ERROR;
    if (in->model->do_step(in, fn, t, h) != CS_OK)
        return CS_ERROR;
    in->time = t + h;
    return CS_OK;
}

cs_status cs_terminate(cs_instance *in, const char *fn)
{
    if (!cs_allowed(in, CS_INIT_MODE | CS_STEP_MODE, fn))
        return CS_ERROR;
    in->mode = CS_TERMINATED;
    return CS_OK;
}
