/*
 * fmu_me.c - Model Exchange (continuous states, their derivatives, events)
 * and directional derivatives of the generic FMU glue (see fmu_instance.h).
 * No FMI header is included here.
 */
#include "fmu_instance.h"
#include "format.h"

#include <math.h>
#include <string.h>

/* ------------------------------------------------------------------------ */
/* Continuous states and derivatives                                         */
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
    if (sa_require_finite(in, fn, "time", t) != SA_OK)
        return SA_ERROR;
    in->s.time = t;
    return SA_OK;
}

sa_status sa_set_states(sa_instance *in, const char *fn, const double x[], size_t nx)
{
    const sa_var *q = sa_var_at_base(SA_VR_STATES);
    size_t j;
    char msg[256];
    if (check_nx(in, fn, x, nx) != SA_OK)
        return SA_ERROR;
    for (j = 0; j < SA_NQ; ++j)
        if (sa_check_value(q->name, j + 1, x[j], msg, sizeof msg))
            return sa_fail(in, "%s: state %s (value not stored)", fn, msg);
    memcpy(in->s.real + SA_VR_STATES, x, SA_NQ * sizeof(double));
    in->s.valid = 0;
    return sa_update(in, fn);
}

sa_status sa_get_states(sa_instance *in, const char *fn, double x[], size_t nx)
{
    if (check_nx(in, fn, x, nx) != SA_OK)
        return SA_ERROR;
    memcpy(x, in->s.real + SA_VR_STATES, SA_NQ * sizeof(double));
    return SA_OK;
}

sa_status sa_get_derivatives(sa_instance *in, const char *fn, double dx[], size_t nx)
{
    if (check_nx(in, fn, dx, nx) != SA_OK || sa_update(in, fn) != SA_OK)
        return SA_ERROR;
    memcpy(dx, in->pt.der, SA_NQ * sizeof(double));
    return SA_OK;
}

sa_status sa_get_nominals(sa_instance *in, const char *fn, double x[], size_t nx)
{
    sa_params p;
    if (check_nx(in, fn, x, nx) != SA_OK)
        return SA_ERROR;
    sa_load(&in->s, &p, NULL, NULL);
    sa_state_nominals(&p, x);
    return SA_OK;
}

/* ------------------------------------------------------------------------ */
/* Events                                                                    */
/* ------------------------------------------------------------------------ */

void sa_enter_event_mode(sa_instance *in)
{
    in->s.mode = SA_EVENT_MODE;
    in->s.valid &= ~SA_VALID_DER; /* the discrete variables are re-evaluated here */
}

sa_status sa_new_discrete_states(sa_instance *in, const char *fn, int *next_time_defined,
                                 double *next_time)
{
    sa_params p;
    const double *q, *u;
    double left, next;
    char a[40], b[40], c[40];
    *next_time_defined = 0;
    *next_time = 0.0;
    if (sa_update(in, fn) != SA_OK)
        return SA_ERROR;
    if (in->cfg.type != SA_MODEL_EXCHANGE)
        return SA_OK;
    sa_load(&in->s, &p, &q, &u);
    left = sa_actuator_pattern(&p, q, u, sa_switch_horizon(in->s.time), NULL);
    if (!(left < HUGE_VAL))
        return SA_OK;
    /* time event: the first rate-limited ramp ends (inputs held constant) */
    next = in->s.time + left;
    if (!isfinite(next)) {
        sa_format_double(in->s.time, a, sizeof a);
        sa_format_double(left, b, sizeof b);
        sa_format_double(next, c, sizeof c);
        return sa_fail(in, "%s: nextEventTime = time + remaining ramp time = %s + %s = %s, but event times "
                       "must be finite", fn, a, b, c);
    }
    *next_time_defined = 1;
    *next_time = next;
    return SA_OK;
}

sa_status sa_enter_continuous_mode(sa_instance *in, const char *fn)
{
    if (sa_update(in, fn) != SA_OK) /* discrete variables final for the values set in Event Mode */
        return SA_ERROR;
    in->s.mode = SA_CONT_MODE;
    return SA_OK;
}

int sa_completed_integrator_step(sa_instance *in)
{
    sa_params p;
    const double *q, *u;
    int sat[SA_NQ], j;
    sa_load(&in->s, &p, &q, &u);
    (void)sa_actuator_pattern(&p, q, u, sa_switch_horizon(in->s.time), sat);
    for (j = 0; j < SA_NQ; ++j)
        if ((sat[j] ? 1u : 0u) != in->s.boolean[SA_VR_SATURATED - SOFTARM_VR_BOOLEAN0 + j])
            return 1; /* step event: the pattern at the current point differs */
    return 0;
}

/* ------------------------------------------------------------------------ */
/* Directional derivatives                                                   */
/* ------------------------------------------------------------------------ */

int sa_is_known(unsigned vr)
{
    const sa_var *v = sa_var_containing(vr, NULL);
    return v && v->type == SA_T_FLOAT64 && ((v->flags & SA_VAR_STATE) || v->causality == SA_C_INPUT);
}

int sa_is_unknown(unsigned vr)
{
    const sa_var *v = sa_var_containing(vr, NULL);
    return v && v->type == SA_T_FLOAT64 && v->get
        && (v->causality == SA_C_OUTPUT || v->causality == SA_C_LOCAL);
}

/* The first element of a in (known or unknown) whose value in v is not
 * finite, logged; SA_OK if none. */
static sa_status first_non_finite(sa_instance *in, const char *fn, int (*in_set)(unsigned),
                                  const double v[SOFTARM_N_FLOAT64], const char *what)
{
    unsigned vr, elem;
    char el[64], val[40];
    for (vr = 0; vr < SOFTARM_N_FLOAT64; ++vr) {
        if (isfinite(v[vr]) || !in_set(vr))
            continue;
        sa_var_element_name(sa_var_containing(vr, &elem), elem, el, sizeof el);
        sa_format_double(v[vr], val, sizeof val);
        return sa_fail(in, "%s: %s of %s = %s, but it must be finite", fn, what, el, val);
    }
    return SA_OK;
}

sa_status sa_dirder_all(sa_instance *in, const char *fn, const double seed[SOFTARM_N_FLOAT64],
                        double out[SOFTARM_N_FLOAT64])
{
    sa_params p;
    sa_point d;
    const double *q, *u;
    if (first_non_finite(in, fn, sa_is_known, seed, "the seed") != SA_OK)
        return SA_ERROR;
    sa_load(&in->s, &p, &q, &u);
    memset(out, 0, SOFTARM_N_FLOAT64 * sizeof(double));
    sa_point_dir(&p, q, u, seed + SA_VR_STATES, seed + SA_VR_INPUTS, &d);
    sa_store_calculated(&d, out, SA_CALC_ALL); /* the deferred ones too: d has them all */
    return first_non_finite(in, fn, sa_is_unknown, out, "the directional derivative");
}
