/* One communication step of a Co-Simulation FMU in one call: set the inputs, doStep, get the outputs.
 *
 * The kernel of softarm_fmu.fmi.exchange (softarm_exchange) and of the compiled two-FMU loop of
 * softarm_fmu.sim.pair (softarm_pair_run, at the end of this file): the Python master's loop calls an FMU's set, doStep
 * and get functions once each per step, and each ctypes call costs microseconds of Python
 * overhead where the FMU's own work is a fraction of that.  Here the three calls are made from C
 * through the function pointers of the library the importer (FMPy) loaded, on the instance it
 * made, in the same order and with the same arguments as the Python master makes them, so the
 * FMU sees exactly the same call sequence.
 *
 * C99, no global state: everything is in the caller's sa_exchange.
 */
#include <math.h>
#include <stddef.h>

#include "fmi2FunctionTypes.h"
#include "fmi3FunctionTypes.h"

/* Which call of softarm_exchange failed (sa_exchange.failed). */
enum { SA_X_NONE = 0, SA_X_SET = 1, SA_X_STEP = 2, SA_X_GET = 3, SA_X_TERMINATE = 4, SA_X_VERSION = 5 }; /* SA_X_VERSION: no functions of that FMI version */

/* Status values from which a call counts as failed: fmi2Error / fmi3Error and worse. */
#define SA_X_ERROR 3

typedef struct sa_exchange {
    int fmi_version;            /* 2 or 3 */
    int failed;                 /* out: SA_X_* of the call that failed, SA_X_NONE */
    int status;                 /* out: the status that call returned */
    void *instance;             /* fmi2Component / fmi3Instance */
    fmi2SetRealTYPE *set2;      /* FMI 2.0: the functions of the loaded library (else NULL) */
    fmi2DoStepTYPE *step2;
    fmi2GetRealTYPE *get2;
    fmi3SetFloat64TYPE *set3;   /* FMI 3.0 */
    fmi3DoStepTYPE *step3;
    fmi3GetFloat64TYPE *get3;
    const unsigned int *vr_in;  /* value references set before the step */
    size_t nvr_in;
    double *in;
    size_t nval_in;
    const unsigned int *vr_out; /* value references read after the step */
    size_t nvr_out;
    double *out;
    size_t nval_out;
} sa_exchange;

static int fail(sa_exchange *x, int which, int status)
{
    x->failed = which;
    x->status = status;
    return which;
}

static int exchange2(sa_exchange *x, double t, double h)
{
    int st;
    if (x->nvr_in > 0) {
        st = (int)x->set2(x->instance, x->vr_in, x->nvr_in, x->in);
        if (st >= SA_X_ERROR)
            return fail(x, SA_X_SET, st);
    }
    st = (int)x->step2(x->instance, t, h, fmi2True);
    if (st >= SA_X_ERROR)
        return fail(x, SA_X_STEP, st);
    if (x->nvr_out > 0) {
        st = (int)x->get2(x->instance, x->vr_out, x->nvr_out, x->out);
        if (st >= SA_X_ERROR)
            return fail(x, SA_X_GET, st);
    }
    return SA_X_NONE;
}

static int exchange3(sa_exchange *x, double t, double h)
{
    int st;
    fmi3Boolean event = fmi3False, terminate = fmi3False, early = fmi3False;
    fmi3Float64 last = 0.0;
    if (x->nvr_in > 0) {
        st = (int)x->set3(x->instance, x->vr_in, x->nvr_in, x->in, x->nval_in);
        if (st >= SA_X_ERROR)
            return fail(x, SA_X_SET, st);
    }
    st = (int)x->step3(x->instance, t, h, fmi3True, &event, &terminate, &early, &last);
    if (st >= SA_X_ERROR)
        return fail(x, SA_X_STEP, st);
    if (terminate)
        return fail(x, SA_X_TERMINATE, st);
    if (x->nvr_out > 0) {
        st = (int)x->get3(x->instance, x->vr_out, x->nvr_out, x->out, x->nval_out);
        if (st >= SA_X_ERROR)
            return fail(x, SA_X_GET, st);
    }
    return SA_X_NONE;
}

/* Set x->in, doStep(t, h), get x->out.  Returns SA_X_NONE, or the SA_X_* of the failed call
 * (also in x->failed, its status in x->status); a failed call is the last one made. */
int softarm_exchange(sa_exchange *x, double t, double h)
{
    x->failed = SA_X_NONE;
    x->status = 0;
    if (x->fmi_version == 2 && x->set2 && x->step2 && x->get2)
        return exchange2(x, t, h);
    if (x->fmi_version == 3 && x->set3 && x->step3 && x->get3)
        return exchange3(x, t, h);
    return fail(x, SA_X_VERSION, 0);
}

/* ---- two FMUs in one loop ------------------------------------------------------------------
 *
 * The Gauss-Seidel loop of the Python master (softarm_fmu.sim.cosim) for a plant and a
 * controller that are both FMUs, every step in C: per step k at t_k = k dt,
 *
 *   ctrl.in  := plant.out[ctrl_from_plant]       (the plant's outputs at t_k)
 *   exchange(ctrl, t_k, dt)                       (set, doStep, get its Float64 outputs)
 *   get the controller's Int32 and Boolean outputs (flags)
 *   plant.in := ctrl.out[plant_from_ctrl]         (must be finite)
 *   exchange(plant, t_k, dt)                      (set, doStep, get: the outputs at t_k+1)
 *
 * with the rows recorded: rec_ctrl[k] = ctrl.out, rec_flags[k] = the flags,
 * rec_plant[k + 1] = plant.out (row 0, the outputs after initialisation, is the caller's).
 * The calls and their order are those of the Python master with the controller FMU, so the
 * recording is the same bit for bit.  The loop stops `hold` steps after the flag `stop_flag`
 * is first true (-1: runs to the end).
 */
/* sa_pair.failed: what ended the loop early. */
enum { SA_P_NONE = 0, SA_P_CTRL = 1, SA_P_INT = 2, SA_P_BOOL = 3, SA_P_NONFINITE = 4, SA_P_PLANT = 5, SA_P_SETUP = 6 };

typedef struct sa_pair {
    sa_exchange *plant;
    sa_exchange *ctrl;
    fmi2GetIntegerTYPE *geti2;      /* the controller's Int32 / Boolean getters (FMI 2.0 or 3.0) */
    fmi2GetBooleanTYPE *getb2;
    fmi3GetInt32TYPE *geti3;
    fmi3GetBooleanTYPE *getb3;
    const unsigned int *vr_int;
    size_t n_int;
    const unsigned int *vr_bool;
    size_t n_bool;
    const size_t *ctrl_from_plant;  /* ctrl->nval_in indices into plant->out */
    const size_t *plant_from_ctrl;  /* plant->nval_in indices into ctrl->out */
    double *rec_plant;              /* (n_steps + 1) rows of plant->nval_out */
    double *rec_ctrl;               /* n_steps rows of ctrl->nval_out */
    int *rec_flags;                 /* n_steps rows of n_int + n_bool */
    long n_steps;
    long stop_flag;                 /* index into a flags row, -1: none */
    long hold;
    double dt;
    long k;                         /* in/out: the next step */
    long done_at;                   /* in/out: the step the stop flag was first seen, -1 */
    int finished;                   /* out: 1 when the loop is over (the end, or the hold after the flag) */
    int failed;                     /* out: SA_P_* */
    int status;                     /* out: the status of a failed Int32 / Boolean call */
} sa_pair;

#define SA_P_MAX_FLAGS 64

/* The flags row: Int32 outputs, then Booleans (0 / 1).  Returns SA_P_NONE or the SA_P_* of the
 * failed call (its status in p->status). */
static int get_flags(sa_pair *p, int *row)
{
    sa_exchange *c = p->ctrl;
    size_t i;
    if (c->fmi_version == 2) {
        if (p->n_int > 0 && (p->status = (int)p->geti2(c->instance, p->vr_int, p->n_int, row)) >= SA_X_ERROR)
            return SA_P_INT;
        if (p->n_bool > 0
            && (p->status = (int)p->getb2(c->instance, p->vr_bool, p->n_bool, row + p->n_int)) >= SA_X_ERROR)
            return SA_P_BOOL;
        return SA_P_NONE;
    }
    {
        fmi3Int32 iv[SA_P_MAX_FLAGS];
        fmi3Boolean bv[SA_P_MAX_FLAGS];
        if (p->n_int > 0 && (p->status = (int)p->geti3(c->instance, p->vr_int, p->n_int, iv, p->n_int)) >= SA_X_ERROR)
            return SA_P_INT;
        if (p->n_bool > 0
            && (p->status = (int)p->getb3(c->instance, p->vr_bool, p->n_bool, bv, p->n_bool)) >= SA_X_ERROR)
            return SA_P_BOOL;
        for (i = 0; i < p->n_int; ++i)
            row[i] = (int)iv[i];
        for (i = 0; i < p->n_bool; ++i)
            row[p->n_int + i] = bv[i] ? 1 : 0;
    }
    return SA_P_NONE;
}

/* Run steps p->k .. min(k_end, n_steps) - 1 (fewer if the loop finishes or fails).  Returns
 * p->failed; p->k is the next step (for a failure: the step that failed). */
int softarm_pair_run(sa_pair *p, long k_end)
{
    sa_exchange *pl = p->plant, *c = p->ctrl;
    const size_t nf = p->n_int + p->n_bool;
    size_t i;
    p->failed = SA_P_NONE;
    p->status = 0;
    if (nf > SA_P_MAX_FLAGS || pl->fmi_version != c->fmi_version
        || (c->fmi_version == 2 && ((p->n_int && !p->geti2) || (p->n_bool && !p->getb2)))
        || (c->fmi_version == 3 && ((p->n_int && !p->geti3) || (p->n_bool && !p->getb3))))
        return p->failed = SA_P_SETUP;
    if (k_end > p->n_steps)
        k_end = p->n_steps;
    while (!p->finished && p->k < k_end) {
        const long k = p->k;
        const double t = (double)k * p->dt;
        int *flags = p->rec_flags + (size_t)k * nf;
        for (i = 0; i < c->nval_in; ++i)
            c->in[i] = pl->out[p->ctrl_from_plant[i]];
        if (softarm_exchange(c, t, p->dt) != SA_X_NONE)
            return p->failed = SA_P_CTRL;
        for (i = 0; i < c->nval_out; ++i)
            p->rec_ctrl[(size_t)k * c->nval_out + i] = c->out[i];
        if ((p->failed = get_flags(p, flags)) != SA_P_NONE)
            return p->failed;
        for (i = 0; i < pl->nval_in; ++i)
            pl->in[i] = c->out[p->plant_from_ctrl[i]];
        for (i = 0; i < pl->nval_in; ++i)
            if (!isfinite(pl->in[i]))
                return p->failed = SA_P_NONFINITE;
        if (softarm_exchange(pl, t, p->dt) != SA_X_NONE)
            return p->failed = SA_P_PLANT;
        for (i = 0; i < pl->nval_out; ++i)
            p->rec_plant[(size_t)(k + 1) * pl->nval_out + i] = pl->out[i];
        p->k = k + 1;
        if (p->stop_flag >= 0 && p->done_at < 0 && flags[p->stop_flag])
            p->done_at = k;
        if (p->done_at >= 0 && k - p->done_at >= p->hold)
            p->finished = 1;
        if (p->k == p->n_steps)
            p->finished = 1;
    }
    return SA_P_NONE;
}
