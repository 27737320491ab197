/*
 * model_vars.c - the model's variables (see model_vars.h): the variable
 * table with each calculated variable's getter, and storage <-> model.
 */
#include "model_vars.h"
#include "format.h"

#include <string.h>

/* The generated header must agree with the physics' array sizes. */
typedef char sa_assert_nq[(SOFTARM_N_STATES == SA_NQ && SOFTARM_SIZE_q == SA_NQ
                           && SOFTARM_SIZE_q_cmd == SA_NQ && SOFTARM_SIZE_der_q == SA_NQ
                           && SOFTARM_SIZE_tau == SA_NQ && SOFTARM_SIZE_rate_max == SA_NQ
                           && SOFTARM_SIZE_q_min == SA_NQ && SOFTARM_SIZE_q_max == SA_NQ
                           && SOFTARM_SIZE_saturated == SA_NQ) ? 1 : -1];
typedef char sa_assert_kin[(SOFTARM_SIZE_J == 3 * SA_NQ && SOFTARM_N_BODY == SA_NBODY
                            && SOFTARM_SIZE_body == 3 * SA_NBODY && SOFTARM_SIZE_x_tip == 3
                            && SOFTARM_SIZE_t_tip == 3
                            && SOFTARM_SIZE_J_body == SA_NBODY * 3 * SA_NQ) ? 1 : -1];

/* ---- getters: where each calculated variable comes from ---------------- */

#define COPY(dst, field) memcpy((dst), &(field), sizeof(field))

static void get_q(const sa_point *pt, double *v) { COPY(v, pt->q); }
static void get_der_q(const sa_point *pt, double *v) { COPY(v, pt->der); }
static void get_kappa(const sa_point *pt, double *v) { v[0] = pt->kin.kappa; }
static void get_phi(const sa_point *pt, double *v) { v[0] = pt->kin.phi; }
static void get_length(const sa_point *pt, double *v) { v[0] = pt->kin.length; }
static void get_x_tip(const sa_point *pt, double *v) { COPY(v, pt->kin.x_tip); }
static void get_t_tip(const sa_point *pt, double *v) { COPY(v, pt->kin.t_tip); }
static void get_J(const sa_point *pt, double *v) { COPY(v, pt->kin.J); }          /* row-major */
static void get_body(const sa_point *pt, double *v) { COPY(v, pt->kin.body); }    /* row-major */
static void get_J_body(const sa_point *pt, double *v) { COPY(v, pt->J_body); }    /* row-major */

/* BIND_<variable>: columns (matrices), rows (3-D arrays), flags, getter
 * (NULL: stored).  Every variable of SOFTARM_VARIABLES needs one (a new
 * variable fails to compile until it is bound here).  Saturated is
 * discrete: the glue stores it where its FMI semantics say (see
 * fmu_instance.c).  J_body is deferred: 2 hyper-dual passes per backbone
 * point, computed only when read. */
#define BIND_r 0, 0, 0, NULL
#define BIND_E 0, 0, 0, NULL
#define BIND_p0 0, 0, 0, NULL
#define BIND_l0 0, 0, 0, NULL
#define BIND_tau 0, 0, 0, NULL
#define BIND_rate_max 0, 0, 0, NULL
#define BIND_q_min 0, 0, 0, NULL
#define BIND_q_max 0, 0, 0, NULL
#define BIND_q_cmd 0, 0, 0, NULL
#define BIND_q 0, 0, SA_VAR_STATE, get_q
#define BIND_der_q 0, 0, 0, get_der_q
#define BIND_kappa 0, 0, 0, get_kappa
#define BIND_phi 0, 0, 0, get_phi
#define BIND_length 0, 0, 0, get_length
#define BIND_x_tip 0, 0, 0, get_x_tip
#define BIND_t_tip 0, 0, 0, get_t_tip
#define BIND_J SA_NQ, 0, 0, get_J
#define BIND_body 3, 0, 0, get_body
#define BIND_J_body SA_NQ, 3, SA_VAR_DEFERRED, get_J_body
#define BIND_saturated 0, 0, 0, NULL

static const sa_var VARS[] = {
    {"time", SOFTARM_VR_time, 1, SA_T_FLOAT64, SA_C_INDEPENDENT, SA_V_CONTINUOUS, 0, 0, 0, NULL},
#define SA_X(cident, name, vr, size, T, C, V) \
    {name, vr, size, SA_T_##T, SA_C_##C, SA_V_##V, BIND_##cident},
    SOFTARM_VARIABLES(SA_X)
#undef SA_X
};
#define N_VARS (sizeof VARS / sizeof VARS[0])

size_t sa_var_count(void) { return N_VARS; }

const sa_var *sa_var_at(size_t i) { return i < N_VARS ? &VARS[i] : NULL; }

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
    if (!v)
        sa_element_name(NULL, 0, 0, 0, buf, n);
    else
        sa_element_name(v->name, v->rows, v->cols, v->size == 1 ? 0 : (size_t)elem + 1, buf, n);
}

/* ---- storage <-> model ------------------------------------------------- */

void sa_load_params(const double real[SOFTARM_N_FLOAT64], sa_params *p)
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

int sa_var_calculated_in(const sa_var *v, unsigned which)
{
    return v->get && (which & ((v->flags & SA_VAR_DEFERRED) ? SA_CALC_DEFERRED : SA_CALC_EAGER));
}

void sa_store_calculated(const sa_point *pt, double real[SOFTARM_N_FLOAT64], unsigned which)
{
    size_t i;
    for (i = 0; i < N_VARS; ++i)
        if (VARS[i].type == SA_T_FLOAT64 && sa_var_calculated_in(&VARS[i], which))
            VARS[i].get(pt, real + VARS[i].vr);
}

void sa_compute_deferred(const sa_params *p, const double q[SA_NQ], sa_point *pt)
{
    sa_body_jacobian(p, q, pt->J_body);
}

int sa_check_stored_values(const double real[SOFTARM_N_FLOAT64], char *msg, size_t n)
{
    size_t i;
    unsigned e;
    for (i = 0; i < N_VARS; ++i) {
        const sa_var *v = &VARS[i];
        if (v->type != SA_T_FLOAT64
            || !(v->causality == SA_C_PARAMETER || v->causality == SA_C_INPUT || (v->flags & SA_VAR_STATE)))
            continue;
        for (e = 0; e < v->size; ++e)
            if (sa_check_value(v->name, v->size == 1 ? 0 : (size_t)e + 1, real[v->vr + e], msg, n))
                return 1;
    }
    return 0;
}
