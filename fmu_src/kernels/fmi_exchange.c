/* One communication step of a Co-Simulation FMU in one call: set the inputs, doStep, get the outputs.
 *
 * The kernel of softarm_fmu.fmi.exchange: the Python master's loop calls an FMU's set, doStep
 * and get functions once each per step, and each ctypes call costs microseconds of Python
 * overhead where the FMU's own work is a fraction of that.  Here the three calls are made from C
 * through the function pointers of the library the importer (FMPy) loaded, on the instance it
 * made, in the same order and with the same arguments as the Python master makes them, so the
 * FMU sees exactly the same call sequence.
 *
 * C99, no global state: everything is in the caller's sa_exchange.
 */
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
    int terminate;              /* out: FMI 3.0 doStep's terminateSimulation */
    void *instance;             /* fmi2Component / fmi3Instance */
    fmi2SetRealTYPE *set2;      /* FMI 2.0: the functions of the loaded library (else NULL) */
    fmi2DoStepTYPE *step2;
    fmi2GetRealTYPE *get2;
    fmi3SetFloat64TYPE *set3;   /* FMI 3.0 */
    fmi3DoStepTYPE *step3;
    fmi3GetFloat64TYPE *get3;
    const unsigned int *vr_in;  /* value references set before the step */
    size_t nvr_in;
    const double *in;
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
    x->terminate = terminate ? 1 : 0;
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
    x->terminate = 0;
    if (x->fmi_version == 2 && x->set2 && x->step2 && x->get2)
        return exchange2(x, t, h);
    if (x->fmi_version == 3 && x->set3 && x->step3 && x->get3)
        return exchange3(x, t, h);
    return fail(x, SA_X_VERSION, 0);
}
