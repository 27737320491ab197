/*
 * supply_fmu.c - SoftArmSupply's CS_MODEL (see supply_fmu.h).
 *
 * Checks: at set time every Float64 finite (cs_fmu.c) and every parameter
 * within its physical range (SUP_BOUNDS, generated from
 * softarm_fmu/fmu/supply_variables.py; the value is not stored); when
 * initialisation ends p_atm < p_supply and p_atm <= p_start <= p_supply.  A
 * doStep needs a finite step size > 0 (any length: the step is exact).
 * Every message names the variable, e.g.
 *   fmi2SetReal: V_bladder = -1 is outside its physical range [1e-09, 1] (value not stored)
 */
#include <math.h>

#include "supply_fmu.h"

static const cs_var VARS[] = {SUP_VARIABLES(CS_VAR_ROW)};
static const double START_F64[SUP_N_FLOAT64] = SUP_START_FLOAT64;
static const int START_I32[SUP_N_INT32] = SUP_START_INT32;

typedef struct {
    unsigned vr;
    double lo, hi;
} bound;

#define BOUND_ROW(name, lo, hi) {SUP_VR_##name, lo, hi},
static const bound BOUNDS[] = {SUP_BOUNDS(BOUND_ROW)};
#undef BOUND_ROW

#define DATA(in) ((sup_data *)(in)->data)
#define P(name) (in->f64[SUP_VR_##name])

static void outputs_from_state(cs_instance *in)
{
    const sup_state *st = &DATA(in)->st;
    P(p) = st->p;
    P(p_reg) = st->p_reg;
    P(m_dot) = st->m_dot;
    P(t_flow_limited) = st->t_flow_limited;
    P(t_supply_limited) = st->t_supply_limited;
    in->i32[SUP_VR_valve_state - SUP_VR_INT32_0] = st->valve;
    in->b[SUP_VR_saturated - SUP_VR_BOOLEAN0] = st->saturated;
}

/* Before initialisation ends both pressures read p_start. */
static void reset(cs_instance *in)
{
    sup_reset(&DATA(in)->cfg, &DATA(in)->st, P(p_start));
    outputs_from_state(in);
}

static int get_float64(const cs_instance *in, const cs_var *v, unsigned elem, double *x)
{
    (void)elem;
    if ((in->mode & (CS_INSTANTIATED | CS_INIT_MODE)) && (v->vr == SUP_VR_p || v->vr == SUP_VR_p_reg)) {
        *x = in->f64[SUP_VR_p_start];
        return 1;
    }
    return 0;
}

static cs_status check_float64(cs_instance *in, const char *fn, const cs_var *v, unsigned elem, const char *nm,
                               double x)
{
    size_t i;
    (void)elem;
    for (i = 0; i < sizeof BOUNDS / sizeof BOUNDS[0]; ++i)
        if (BOUNDS[i].vr == v->vr && !(x >= BOUNDS[i].lo && x <= BOUNDS[i].hi))
            return cs_fail(in, "%s: %s = %g is outside its physical range [%g, %g] (value not stored)", fn, nm, x,
                           BOUNDS[i].lo, BOUNDS[i].hi);
    return CS_OK;
}

static cs_status exit_init(cs_instance *in, const char *fn)
{
    sup_config *c = &DATA(in)->cfg;
    if (!(P(p_atm) < P(p_supply)))
        return cs_fail(in, "%s: p_atm = %g must be below p_supply = %g", fn, P(p_atm), P(p_supply));
    if (!(P(p_start) >= P(p_atm) && P(p_start) <= P(p_supply)))
        return cs_fail(in, "%s: p_start = %g must lie in [p_atm, p_supply] = [%g, %g]", fn, P(p_start), P(p_atm),
                       P(p_supply));
    c->p_supply = P(p_supply);
    c->p_atm = P(p_atm);
    c->tau_reg = P(tau_reg);
    c->G = P(G);
    c->m_dot_max = P(m_dot_max);
    c->V = P(V_bladder) + P(V_hose);
    c->R = P(R);
    c->T = P(T);
    sup_prepare(c);
    sup_reset(c, &DATA(in)->st, P(p_start));
    outputs_from_state(in);
    return CS_OK;
}

static cs_status do_step(cs_instance *in, const char *fn, double t, double h)
{
    if (!isfinite(t) || !isfinite(h) || !(h > 0))
        return cs_fail(in, "%s: currentCommunicationPoint = %g, communicationStepSize = %g: need finite values and "
                       "a step size > 0", fn, t, h);
    sup_step(&DATA(in)->cfg, &DATA(in)->st, P(p_set), h);
    outputs_from_state(in);
    return CS_OK;
}

const cs_model CS_MODEL = {
    "SoftArmSupply",
    VARS, sizeof VARS / sizeof VARS[0],
    SUP_VR_time,
    SUP_N_FLOAT64,
    SUP_VR_INT32_0, SUP_N_INT32,
    SUP_VR_BOOLEAN0, SUP_N_BOOLEAN,
    START_F64, START_I32,
    sizeof(sup_data),
    reset,
    exit_init,
    do_step,
    check_float64,
    NULL,
    get_float64,
    "Float64, Int32 and Boolean",
};
