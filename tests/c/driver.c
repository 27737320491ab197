/*
 * driver.c - C test driver of the SoftArm FMU sources.
 *
 * Links the FMU sources directly (no dlopen): build twice,
 *   -DSA_DRIVER_FMI=2 with every .c file of fmu_src/SoftArm but fmi3Functions.c
 *   -DSA_DRIVER_FMI=3 with every .c file of fmu_src/SoftArm but fmi2Functions.c
 * and run under -fsanitize=address,undefined.  It exercises the physics
 * (against an independent transcription of docs/model.md#kinematics and #actuator-dynamics and central
 * differences), the whole FMI API of that version (CS and ME), the error
 * paths (illegal call sequences, invalid values, NULL pointers, unknown value
 * references, corrupted FMU states), FMU state save/restore and
 * serialisation into a fresh instance.  Prints one line per failed check and
 * exits 1 if any check failed.
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "model.h"
#include "vr.h"

#ifndef SA_DRIVER_FMI
#define SA_DRIVER_FMI 2
#endif

#if SA_DRIVER_FMI == 2
#include "fmi2Functions.h"
#else
#include "fmi3Functions.h"
#endif

#define PI 3.14159265358979323846

/* Defaults: the start values of the Float64 storage, indexed by value
 * reference, as generated into vr.h from softarm_fmu/variables.py (the one
 * source of truth; no default is typed in here). */
static const double START[] = SOFTARM_START_FLOAT64;
typedef char driver_assert_start[(sizeof START / sizeof START[0] == SOFTARM_N_FLOAT64) ? 1 : -1];
static const double *const Q_START = START + SOFTARM_VR_q;

/* The default parameters, read from the generated table by value reference
 * (the driver's own mapping, independent of the FMU glue). */
static void default_params(sa_params *p)
{
    int j;
    p->r = START[SOFTARM_VR_r];
    p->E = START[SOFTARM_VR_E];
    p->p0 = START[SOFTARM_VR_p0];
    p->l0 = START[SOFTARM_VR_l0];
    for (j = 0; j < SA_NQ; ++j) {
        p->tau[j] = START[SOFTARM_VR_tau + j];
        p->rate_max[j] = START[SOFTARM_VR_rate_max + j];
        p->q_min[j] = START[SOFTARM_VR_q_min + j];
        p->q_max[j] = START[SOFTARM_VR_q_max + j];
    }
}

/* ------------------------------------------------------------------------ */
/* Checks                                                                    */
/* ------------------------------------------------------------------------ */

static int n_checks, n_failed;

static void check_at(int ok, const char *file, int line, const char *fmt, ...)
{
    va_list ap;
    ++n_checks;
    if (ok)
        return;
    ++n_failed;
    fprintf(stderr, "FAIL %s:%d: ", file, line);
    va_start(ap, fmt);
    vfprintf(stderr, fmt, ap);
    va_end(ap);
    fputc('\n', stderr);
}
#define CHECK(cond, ...) check_at((cond) ? 1 : 0, __FILE__, __LINE__, __VA_ARGS__)

/* |a - b| <= rtol (|b| + scale) */
static int close_to(double a, double b, double rtol, double scale)
{
    return isfinite(a) && isfinite(b) && fabs(a - b) <= rtol * (fabs(b) + scale);
}

/* ------------------------------------------------------------------------ */
/* Log capture (the host environment)                                        */
/* ------------------------------------------------------------------------ */

typedef struct {
    char text[1 << 16];
    size_t len;
    int n_messages;
    int n_errors;
} log_capture;

static log_capture LOG;

static void log_clear(void)
{
    LOG.len = 0;
    LOG.text[0] = '\0';
    LOG.n_messages = 0;
    LOG.n_errors = 0;
}

static void log_append(int status, const char *category, const char *message)
{
    int n = snprintf(LOG.text + LOG.len, sizeof LOG.text - LOG.len, "[%d %s] %s\n", status,
                     category ? category : "(null)", message ? message : "(null)");
    if (n > 0 && LOG.len + (size_t)n < sizeof LOG.text)
        LOG.len += (size_t)n;
    ++LOG.n_messages;
    if (status >= 3)
        ++LOG.n_errors;
}

static int log_has(const char *s) { return strstr(LOG.text, s) != NULL; }

/* ------------------------------------------------------------------------ */
/* Version adapter: the same scenarios run against FMI 2.0 and FMI 3.0        */
/* ------------------------------------------------------------------------ */

enum { ST_OK = 0, ST_WARNING = 1, ST_DISCARD = 2, ST_ERROR = 3 };

typedef struct {
    void *c;
    int cs; /* 1: Co-Simulation, 0: Model Exchange */
} H;

#if SA_DRIVER_FMI == 2

static void logger2(fmi2ComponentEnvironment env, fmi2String name, fmi2Status st, fmi2String cat,
                    fmi2String msg, ...)
{
    char buf[4096];
    va_list ap;
    (void)name;
    if (env != &LOG)
        log_append(9, "wrong-environment", "logger called with a wrong componentEnvironment");
    va_start(ap, msg); /* the message is a printf format */
    vsnprintf(buf, sizeof buf, msg, ap);
    va_end(ap);
    log_append((int)st, cat, buf);
}

static void *alloc2(size_t n, size_t size) { return calloc(n, size); }
static void free2(void *p) { free(p); }

static const fmi2CallbackFunctions CALLBACKS = {logger2, alloc2, free2, NULL, &LOG};

static int h_new(H *h, const char *name, int cs, int logging_on)
{
    h->cs = cs;
    h->c = fmi2Instantiate(name, cs ? fmi2CoSimulation : fmi2ModelExchange, "{guid}", "file:///tmp",
                           &CALLBACKS, fmi2False, logging_on ? fmi2True : fmi2False);
    return h->c != NULL;
}
static void h_free(H *h) { fmi2FreeInstance(h->c); h->c = NULL; }
static int h_init(H *h)
{
    int st = fmi2SetupExperiment(h->c, fmi2False, 0.0, 0.0, fmi2False, 0.0);
    if (st != ST_OK)
        return st;
    return fmi2EnterInitializationMode(h->c);
}
static int h_exit(H *h) { return fmi2ExitInitializationMode(h->c); }
static int h_get(H *h, unsigned vr, unsigned n, double *v)
{
    fmi2ValueReference r[SOFTARM_N_FLOAT64];
    unsigned i;
    for (i = 0; i < n; ++i)
        r[i] = vr + i;
    return fmi2GetReal(h->c, r, n, v);
}
static int h_set(H *h, unsigned vr, unsigned n, const double *v)
{
    fmi2ValueReference r[SOFTARM_N_FLOAT64];
    unsigned i;
    for (i = 0; i < n; ++i)
        r[i] = vr + i;
    return fmi2SetReal(h->c, r, n, v);
}
static int h_getb(H *h, unsigned vr, unsigned n, int *v)
{
    fmi2ValueReference r[16] = {0};
    fmi2Boolean b[16] = {0};
    unsigned i;
    int st;
    for (i = 0; i < n; ++i)
        r[i] = vr + i;
    st = fmi2GetBoolean(h->c, r, n, b);
    for (i = 0; i < n; ++i)
        v[i] = b[i] ? 1 : 0;
    return st;
}
static int h_step(H *h, double t, double dt) { return fmi2DoStep(h->c, t, dt, fmi2True); }
static int h_reset(H *h) { return fmi2Reset(h->c); }
static int h_terminate(H *h) { return fmi2Terminate(h->c); }
static int h_dirder(H *h, unsigned uvr, unsigned un, unsigned kvr, const double seed[6], double *out)
{
    fmi2ValueReference u[SOFTARM_N_FLOAT64], k[6];
    unsigned i;
    for (i = 0; i < un; ++i)
        u[i] = uvr + i;
    for (i = 0; i < 6; ++i)
        k[i] = kvr + i;
    return fmi2GetDirectionalDerivative(h->c, u, un, k, 6, seed, out);
}
static int h_get_state(H *h, void **s) { return fmi2GetFMUstate(h->c, s); }
static int h_set_state(H *h, void *s) { return fmi2SetFMUstate(h->c, s); }
static int h_free_state(H *h, void **s) { return fmi2FreeFMUstate(h->c, s); }
static int h_ser_size(H *h, void *s, size_t *n) { return fmi2SerializedFMUstateSize(h->c, s, n); }
static int h_serialize(H *h, void *s, unsigned char *b, size_t n)
{
    return fmi2SerializeFMUstate(h->c, s, (fmi2Byte *)b, n);
}
static int h_deserialize(H *h, const unsigned char *b, size_t n, void **s)
{
    return fmi2DeSerializeFMUstate(h->c, (const fmi2Byte *)b, n, s);
}
/* One event iteration (ME, Event Mode): must converge at once; *next_defined
 * and *next_time: the time event the FMU asks for. */
static int h_discrete(H *h, int *next_defined, double *next_time)
{
    fmi2EventInfo ei;
    int st = fmi2NewDiscreteStates(h->c, &ei);
    if (st != ST_OK)
        return st;
    if (ei.newDiscreteStatesNeeded || ei.terminateSimulation || ei.nominalsOfContinuousStatesChanged
        || ei.valuesOfContinuousStatesChanged)
        return ST_ERROR;
    *next_defined = ei.nextEventTimeDefined ? 1 : 0;
    *next_time = ei.nextEventTime;
    return ST_OK;
}
static int h_enter_event(H *h) { return fmi2EnterEventMode(h->c); }
static int h_cont(H *h) { return fmi2EnterContinuousTimeMode(h->c); }
static int h_set_time(H *h, double t) { return fmi2SetTime(h->c, t); }
static int h_set_x(H *h, const double *x, size_t n) { return fmi2SetContinuousStates(h->c, x, n); }
static int h_get_x(H *h, double *x, size_t n) { return fmi2GetContinuousStates(h->c, x, n); }
static int h_get_dx(H *h, double *x, size_t n) { return fmi2GetDerivatives(h->c, x, n); }
static int h_get_nominals(H *h, double *x, size_t n) { return fmi2GetNominalsOfContinuousStates(h->c, x, n); }
static int h_completed(H *h, int *enter_event)
{
    fmi2Boolean enter = fmi2True, term = fmi2True;
    int st = fmi2CompletedIntegratorStep(h->c, fmi2True, &enter, &term);
    *enter_event = enter ? 1 : 0;
    return (st == ST_OK && !term) ? ST_OK : ST_ERROR;
}
static int h_logging(H *h, int on, size_t n, const char *const *cats)
{
    return fmi2SetDebugLogging(h->c, on ? fmi2True : fmi2False, n, cats);
}

#else /* FMI 3.0 */

static void logger3(fmi3InstanceEnvironment env, fmi3Status st, fmi3String cat, fmi3String msg)
{
    if (env != &LOG)
        log_append(9, "wrong-environment", "logger called with a wrong instanceEnvironment");
    log_append((int)st, cat, msg);
}

static int h_new(H *h, const char *name, int cs, int logging_on)
{
    h->cs = cs;
    if (cs)
        h->c = fmi3InstantiateCoSimulation(name, "{token}", "/tmp", fmi3False, logging_on ? fmi3True : fmi3False,
                                           fmi3False, fmi3False, NULL, 0, &LOG, logger3, NULL);
    else
        h->c = fmi3InstantiateModelExchange(name, "{token}", "/tmp", fmi3False, logging_on ? fmi3True : fmi3False,
                                            &LOG, logger3);
    return h->c != NULL;
}
static void h_free(H *h) { fmi3FreeInstance(h->c); h->c = NULL; }
static int h_init(H *h) { return fmi3EnterInitializationMode(h->c, fmi3False, 0.0, 0.0, fmi3False, 0.0); }
static int h_exit(H *h) { return fmi3ExitInitializationMode(h->c); }
static int h_get(H *h, unsigned vr, unsigned n, double *v)
{
    fmi3ValueReference r = vr;
    return fmi3GetFloat64(h->c, &r, 1, v, n);
}
static int h_set(H *h, unsigned vr, unsigned n, const double *v)
{
    fmi3ValueReference r = vr;
    return fmi3SetFloat64(h->c, &r, 1, v, n);
}
static int h_getb(H *h, unsigned vr, unsigned n, int *v)
{
    fmi3ValueReference r = vr;
    fmi3Boolean b[16];
    unsigned i;
    int st = fmi3GetBoolean(h->c, &r, 1, b, n);
    for (i = 0; i < n; ++i)
        v[i] = b[i] ? 1 : 0;
    return st;
}
static int h_step(H *h, double t, double dt)
{
    fmi3Boolean ev = fmi3True, term = fmi3True, early = fmi3True;
    fmi3Float64 last = -1.0;
    int st = fmi3DoStep(h->c, t, dt, fmi3True, &ev, &term, &early, &last);
    if (st == ST_OK && (ev || term || early || last != t + dt))
        return ST_ERROR;
    return st;
}
static int h_reset(H *h) { return fmi3Reset(h->c); }
static int h_terminate(H *h) { return fmi3Terminate(h->c); }
static int h_dirder(H *h, unsigned uvr, unsigned un, unsigned kvr, const double seed[6], double *out)
{
    fmi3ValueReference u = uvr, k = kvr;
    return fmi3GetDirectionalDerivative(h->c, &u, 1, &k, 1, seed, 6, out, un);
}
static int h_get_state(H *h, void **s) { return fmi3GetFMUState(h->c, s); }
static int h_set_state(H *h, void *s) { return fmi3SetFMUState(h->c, s); }
static int h_free_state(H *h, void **s) { return fmi3FreeFMUState(h->c, s); }
static int h_ser_size(H *h, void *s, size_t *n) { return fmi3SerializedFMUStateSize(h->c, s, n); }
static int h_serialize(H *h, void *s, unsigned char *b, size_t n) { return fmi3SerializeFMUState(h->c, s, b, n); }
static int h_deserialize(H *h, const unsigned char *b, size_t n, void **s)
{
    return fmi3DeserializeFMUState(h->c, b, n, s);
}
static int h_discrete(H *h, int *next_defined, double *next_time)
{
    fmi3Boolean need = fmi3True, term = fmi3True, nom = fmi3True, val = fmi3True, def = fmi3True;
    fmi3Float64 next = -1.0;
    int st = fmi3UpdateDiscreteStates(h->c, &need, &term, &nom, &val, &def, &next);
    if (st != ST_OK)
        return st;
    if (need || term || nom || val)
        return ST_ERROR;
    *next_defined = def ? 1 : 0;
    *next_time = next;
    return ST_OK;
}
static int h_enter_event(H *h) { return fmi3EnterEventMode(h->c); }
static int h_cont(H *h) { return fmi3EnterContinuousTimeMode(h->c); }
static int h_set_time(H *h, double t) { return fmi3SetTime(h->c, t); }
static int h_set_x(H *h, const double *x, size_t n) { return fmi3SetContinuousStates(h->c, x, n); }
static int h_get_x(H *h, double *x, size_t n) { return fmi3GetContinuousStates(h->c, x, n); }
static int h_get_dx(H *h, double *x, size_t n) { return fmi3GetContinuousStateDerivatives(h->c, x, n); }
static int h_get_nominals(H *h, double *x, size_t n) { return fmi3GetNominalsOfContinuousStates(h->c, x, n); }
static int h_completed(H *h, int *enter_event)
{
    fmi3Boolean enter = fmi3True, term = fmi3True;
    int st = fmi3CompletedIntegratorStep(h->c, fmi3True, &enter, &term);
    *enter_event = enter ? 1 : 0;
    return (st == ST_OK && !term) ? ST_OK : ST_ERROR;
}
static int h_logging(H *h, int on, size_t n, const char *const *cats)
{
    return fmi3SetDebugLogging(h->c, on ? fmi3True : fmi3False, n, cats);
}

#endif

/* Event iteration, then Continuous-Time Mode (ME, from Event Mode). */
static int h_enter_cont(H *h)
{
    int defined;
    double next;
    int st = h_discrete(h, &defined, &next);
    return st != ST_OK ? st : h_cont(h);
}

/* Set one element of an array variable (FMI 3.0 transfers the whole array:
 * the other elements are given in `others`). */
static int h_set_elem(H *h, unsigned vr, unsigned n, const double *others, unsigned elem, double v)
{
    double a[SOFTARM_N_FLOAT64];
#if SA_DRIVER_FMI == 2
    (void)n;
    (void)others;
    (void)a;
    return h_set(h, vr + elem, 1, &v);
#else
    memcpy(a, others, n * sizeof(double));
    a[elem] = v;
    return h_set(h, vr, n, a);
#endif
}

/* ------------------------------------------------------------------------ */
/* Independent transcription of docs/model.md#kinematics and #actuator-dynamics                          */
/* ------------------------------------------------------------------------ */

typedef struct {
    double kappa, phi, l, x[3], t[3], body[SA_NBODY][3];
} ref_out;

static void cross(const double a[3], const double b[3], double c[3])
{
    c[0] = a[1] * b[2] - a[2] * b[1];
    c[1] = a[2] * b[0] - a[0] * b[2];
    c[2] = a[0] * b[1] - a[1] * b[0];
}

/* g1 = (1 - cos th)/th^2 = 2 sin^2(th/2)/th^2 and g2 = sin th/th as functions
 * of th (stable for every th > 0; limits at th = 0). */
static void ref_g(double th, double *g1, double *g2)
{
    if (th == 0.0) {
        *g1 = 0.5;
        *g2 = 1.0;
    } else {
        const double s = sin(0.5 * th);
        *g1 = 2.0 * s * s / (th * th);
        *g2 = sin(th) / th;
    }
}

static void ref_kin(double r, double E, double p0, double l0, const double q[6], ref_out *o)
{
    /* cos and sin of 2 pi i / 3, i = 1, 2, 3 */
    static const double C[3] = {-0.5, -0.5, 1.0};
    static const double S[3] = {0.86602540378443864676, -0.86602540378443864676, 0.0};
    const double A = PI * r * r, I = PI * r * r * r * r / 2.0;
    double M[3] = {0.0, 0.0, 0.0}, kx, ky, F, g1, g2;
    int i, c;
    for (i = 0; i < 3; ++i) {
        const double ri[3] = {r * C[i], r * S[i], 0.0}, f[3] = {0.0, 0.0, -q[2 + i]};
        double m[3];
        cross(ri, f, m);
        for (c = 0; c < 3; ++c)
            M[c] += m[c];
    }
    kx = M[1] / (E * I);
    ky = -M[0] / (E * I);
    o->kappa = sqrt(kx * kx + ky * ky);
    o->phi = o->kappa == 0.0 ? 0.0 : atan2(ky, kx);
    F = (q[5] - p0) * A - (q[2] + q[3] + q[4]);
    o->l = l0 * (1.0 + F / (E * A));
    ref_g(o->kappa * o->l, &g1, &g2);
    o->x[0] = q[0] + kx * o->l * o->l * g1;
    o->x[1] = q[1] + ky * o->l * o->l * g1;
    o->x[2] = o->l * g2;
    o->t[0] = kx * o->l * g2;
    o->t[1] = ky * o->l * g2;
    o->t[2] = cos(o->kappa * o->l);
    for (i = 0; i < SA_NBODY; ++i) {
        const double s = o->l * i / 10.0;
        ref_g(o->kappa * s, &g1, &g2);
        o->body[i][0] = q[0] + kx * s * s * g1;
        o->body[i][1] = q[1] + ky * s * s * g1;
        o->body[i][2] = s * g2;
    }
}

/* deterministic uniform numbers in [0, 1) */
static unsigned long long rng_state = 88172645463325252ULL;
static double urand(void)
{
    rng_state ^= rng_state << 13;
    rng_state ^= rng_state >> 7;
    rng_state ^= rng_state << 17;
    return (double)(rng_state >> 11) * (1.0 / 9007199254740992.0);
}

static void random_q(const sa_params *p, double q[6])
{
    int j;
    for (j = 0; j < 6; ++j)
        q[j] = p->q_min[j] + (p->q_max[j] - p->q_min[j]) * urand();
}

/* ------------------------------------------------------------------------ */
/* Physics through model.h                                                   */
/* ------------------------------------------------------------------------ */

static void test_physics(void)
{
    sa_params p;
    sa_kin k, k1, k2, dk;
    double q[6], worst = 0.0;
    int n, c, j, i;

    default_params(&p);

    /* shape functions: series and closed form agree at the switch s = 2 */
    {
        double a1[3], a2[3], ac[3], b1[3], b2[3], bc[3];
        sa_shape_functions(2.0 * (1.0 - 1e-15), a1, a2, ac);
        sa_shape_functions(2.0 * (1.0 + 1e-15), b1, b2, bc);
        for (i = 0; i < 3; ++i) {
            CHECK(close_to(a1[i], b1[i], 1e-13, 0.0), "g1 derivative %d continuous at s = 2: %.17g vs %.17g", i, a1[i], b1[i]);
            CHECK(close_to(a2[i], b2[i], 1e-13, 0.0), "g2 derivative %d continuous at s = 2", i);
            CHECK(close_to(ac[i], bc[i], 1e-13, 0.0), "cos derivative %d continuous at s = 2", i);
        }
        sa_shape_functions(0.0, a1, a2, ac);
        CHECK(a1[0] == 0.5 && a1[1] == -1.0 / 24.0 && a2[0] == 1.0 && a2[1] == -1.0 / 6.0 && ac[0] == 1.0
                  && ac[1] == -0.5, "shape functions at s = 0");
        sa_shape_functions(9.0, a1, a2, ac);
        CHECK(close_to(a1[0], (1.0 - cos(3.0)) / 9.0, 1e-15, 0.0) && close_to(a2[0], sin(3.0) / 3.0, 1e-15, 0.0)
                  && close_to(ac[0], cos(3.0), 1e-15, 0.0), "shape functions at theta = 3");
    }

    /* 2000 random configurations against the independent transcription */
    for (n = 0; n < 2000; ++n) {
        ref_out ro;
        double scale;
        random_q(&p, q);
        if (n % 10 == 0)
            q[3] = q[4] = q[2]; /* straight */
        sa_kinematics(&p, q, &k);
        ref_kin(p.r, p.E, p.p0, p.l0, q, &ro);
        /* positions: relative to the magnitude of the terms summed */
        scale = fabs(q[0]) + fabs(q[1]) + ro.l;
        for (c = 0; c < 3; ++c) {
            worst = fmax(worst, fabs(k.x_tip[c] - ro.x[c]) / scale);
            CHECK(close_to(k.x_tip[c], ro.x[c], 1e-12, scale), "x_tip[%d] at config %d: %.17g vs %.17g", c, n,
                  k.x_tip[c], ro.x[c]);
            CHECK(close_to(k.t_tip[c], ro.t[c], 1e-12, 1.0), "t_tip[%d] at config %d", c, n);
            for (i = 0; i < SA_NBODY; ++i)
                CHECK(close_to(k.body[i][c], ro.body[i][c], 1e-12, scale), "body[%d][%d] at config %d", i, c, n);
        }
        CHECK(close_to(k.length, ro.l, 1e-12, 0.0), "length at config %d", n);
        CHECK(close_to(k.kappa, ro.kappa, 1e-12, 1e-12), "kappa at config %d", n);
        if (ro.kappa > 1e-3)
            CHECK(close_to(k.phi, ro.phi, 1e-12, 1e-3), "phi at config %d", n);
        for (c = 0; c < 3; ++c)
            CHECK(k.body[SA_NBODY - 1][c] == k.x_tip[c], "last body point is the tip");
        CHECK(k.body[0][0] == q[0] && k.body[0][1] == q[1] && k.body[0][2] == 0.0, "first body point is the base");
        if (q[2] == q[3] && q[3] == q[4]) {
            CHECK(k.kappa == 0.0 && k.phi == 0.0, "straight: kappa = phi = 0 exactly");
            CHECK(k.x_tip[0] == q[0] && k.x_tip[1] == q[1] && k.x_tip[2] == k.length, "straight: tip exactly above base");
            CHECK(k.t_tip[0] == 0.0 && k.t_tip[1] == 0.0 && k.t_tip[2] == 1.0, "straight: tangent exactly (0,0,1)");
        }
        for (c = 0; c < 3; ++c)
            for (j = 0; j < 6; ++j)
                CHECK(isfinite(k.J[c][j]), "J finite");
    }
    printf("physics: worst x_tip deviation from the reference %.3g (relative to |x_b|+|y_b|+l)\n", worst);

    /* tendon 3 alone moves the tip towards +x */
    {
        const double q3[6] = {0.0, 0.0, 0.0, 0.0, 3.0, Q_START[5]};
        sa_kinematics(&p, q3, &k);
        CHECK(k.x_tip[0] > 0.01 && fabs(k.x_tip[1]) < 1e-15 && fabs(k.phi) < 1e-15, "tendon 3 pulls the tip to +x: %g %g",
              k.x_tip[0], k.x_tip[1]);
    }

    /* J against central differences, dJ and d(everything) against central
     * differences of the analytic values, including straight configurations */
    {
        double worst_j = 0.0, worst_dj = 0.0;
        for (n = 0; n < 200; ++n) {
            double v[6], h[6], jmax = 0.0, djmax = 0.0;
            random_q(&p, q);
            if (n % 4 == 0)
                q[3] = q[4] = q[2];
            for (j = 0; j < 6; ++j) {
                v[j] = (p.q_max[j] - p.q_min[j]) * (urand() - 0.5);
                h[j] = 1e-5 * (p.q_max[j] - p.q_min[j]);
            }
            sa_kinematics(&p, q, &k);
            for (j = 0; j < 6; ++j) {
                double qp[6], qm[6], col = 0.0;
                memcpy(qp, q, sizeof qp);
                memcpy(qm, q, sizeof qm);
                qp[j] += h[j];
                qm[j] -= h[j];
                sa_kinematics(&p, qp, &k1);
                sa_kinematics(&p, qm, &k2);
                for (c = 0; c < 3; ++c)
                    col = fmax(col, fabs(k.J[c][j]));
                for (c = 0; c < 3; ++c) {
                    const double fd = (k1.x_tip[c] - k2.x_tip[c]) / (2.0 * h[j]);
                    const double e = fabs(fd - k.J[c][j]) / (col + 1e-300);
                    worst_j = fmax(worst_j, e);
                    CHECK(e < 1e-7, "J[%d][%d] vs central difference: %.17g vs %.17g (config %d)", c, j, k.J[c][j], fd, n);
                }
            }
            /* directional derivatives along v */
            sa_kinematics_dir(&p, q, v, &dk);
            {
                const double t = 1e-6;
                double qp[6], qm[6];
                for (j = 0; j < 6; ++j) {
                    qp[j] = q[j] + t * v[j];
                    qm[j] = q[j] - t * v[j];
                }
                sa_kinematics(&p, qp, &k1);
                sa_kinematics(&p, qm, &k2);
                for (c = 0; c < 3; ++c) {
                    double jv = 0.0;
                    for (j = 0; j < 6; ++j) {
                        jv += k.J[c][j] * v[j];
                        djmax = fmax(djmax, fabs(dk.J[c][j]));
                        jmax = fmax(jmax, fabs(k.J[c][j]));
                    }
                    CHECK(close_to(dk.x_tip[c], jv, 1e-13, fabs(v[0]) + fabs(v[1]) + 1e-3),
                          "dx_tip[%d] = J v (config %d): %.17g vs %.17g", c, n, dk.x_tip[c], jv);
                    CHECK(close_to(dk.t_tip[c], (k1.t_tip[c] - k2.t_tip[c]) / (2 * t), 1e-6, 1.0), "dt_tip[%d]", c);
                }
                for (c = 0; c < 3; ++c)
                    for (j = 0; j < 6; ++j) {
                        const double fd = (k1.J[c][j] - k2.J[c][j]) / (2 * t);
                        const double e = fabs(fd - dk.J[c][j]) / (djmax + 1e-300);
                        worst_dj = fmax(worst_dj, e);
                        CHECK(e < 1e-5, "dJ[%d][%d] vs central difference (config %d): %.17g vs %.17g", c, j, n,
                              dk.J[c][j], fd);
                    }
                for (i = 0; i < SA_NBODY; ++i)
                    for (c = 0; c < 3; ++c)
                        CHECK(close_to(dk.body[i][c], (k1.body[i][c] - k2.body[i][c]) / (2 * t), 1e-6, 1.0),
                              "dbody[%d][%d]", i, c);
                CHECK(close_to(dk.length, (k1.length - k2.length) / (2 * t), 1e-7, 1e-3), "dlength");
                /* J_body: tip row = J and its directional derivative = dJ bit for bit; J_body v =
                 * dbody; dJ_body vs central differences of J_body */
                {
                    static double jb[SA_NBODY][3][SA_NQ], jb1[SA_NBODY][3][SA_NQ], jb2[SA_NBODY][3][SA_NQ],
                        djb[SA_NBODY][3][SA_NQ];
                    double djbmax = 0.0;
                    sa_body_jacobian(&p, q, jb);
                    sa_body_jacobian(&p, qp, jb1);
                    sa_body_jacobian(&p, qm, jb2);
                    sa_body_jacobian_dir(&p, q, v, djb);
                    for (c = 0; c < 3; ++c)
                        for (j = 0; j < 6; ++j) {
                            CHECK(jb[SA_NBODY - 1][c][j] == k.J[c][j], "J_body tip row = J [%d][%d]", c, j);
                            CHECK(djb[SA_NBODY - 1][c][j] == dk.J[c][j], "dJ_body tip row = dJ [%d][%d]", c, j);
                        }
                    for (i = 0; i < SA_NBODY; ++i)
                        for (c = 0; c < 3; ++c) {
                            double jv = 0.0;
                            for (j = 0; j < 6; ++j) {
                                jv += jb[i][c][j] * v[j];
                                djbmax = fmax(djbmax, fabs(djb[i][c][j]));
                            }
                            CHECK(close_to(dk.body[i][c], jv, 1e-13, fabs(v[0]) + fabs(v[1]) + 1e-3),
                                  "dbody[%d][%d] = J_body v (config %d): %.17g vs %.17g", i, c, n, dk.body[i][c], jv);
                        }
                    for (i = 0; i < SA_NBODY; ++i)
                        for (c = 0; c < 3; ++c)
                            for (j = 0; j < 6; ++j) {
                                const double fd = (jb1[i][c][j] - jb2[i][c][j]) / (2 * t);
                                CHECK(fabs(fd - djb[i][c][j]) / (djbmax + 1e-300) < 1e-5,
                                      "dJ_body[%d][%d][%d] vs central difference (config %d): %.17g vs %.17g",
                                      i, c, j, n, djb[i][c][j], fd);
                            }
                }
                if (q[2] == q[3] && q[3] == q[4]) {
                    CHECK(dk.kappa == 0.0 && dk.phi == 0.0, "d kappa, d phi = 0 at kappa = 0 (documented)");
                } else if (k.kappa > 1e-2) {
                    CHECK(close_to(dk.kappa, (k1.kappa - k2.kappa) / (2 * t), 1e-6, 1e-3), "dkappa");
                    CHECK(close_to(dk.phi, (k1.phi - k2.phi) / (2 * t), 1e-6, 1e-3), "dphi");
                }
                (void)jmax;
            }
        }
        printf("physics: worst J vs central differences %.3g, dJ %.3g (column/max relative)\n", worst_j, worst_dj);
    }

    /* actuator closed form */
    {
        const double u[6] = {0.3, -2.0, 4.5, 0.0, 7.0, 2.4e5};
        double qa[6], qb[6], qs[6];
        int sat[6];
        memcpy(qa, Q_START, sizeof qa);
        memcpy(qb, qa, sizeof qa);
        memcpy(qs, qa, sizeof qa);
        sa_actuator_step(&p, qa, u, 1.0, qa, sat);
        for (n = 0; n < 50; ++n)
            sa_actuator_step(&p, qb, u, 0.02, qb, NULL);
        for (j = 0; j < 6; ++j)
            CHECK(close_to(qa[j], qb[j], 1e-12, p.q_max[j] - p.q_min[j]), "1 step of 1 s = 50 of 0.02 s: q[%d] %.17g %.17g",
                  j, qa[j], qb[j]);
        {
            /* x: rate-limited (R = rate_max[1]) until |u - q| = R tau, at t1 */
            const double R = p.rate_max[0], tau = p.tau[0], e0 = u[0] - Q_START[0];
            const double t1 = (e0 - R * tau) / R;
            CHECK(e0 > 0.0 && t1 > 1.0 && t1 < 5.0, "scenario: x rate-limited beyond 1 s, lag before 5 s (t1 = %g)", t1);
            CHECK(close_to(qa[0], Q_START[0] + R * 1.0, 1e-14, 0.0) && sat[0], "base x rate-limited: %.17g", qa[0]);
            CHECK(sat[1] && sat[4], "clamped set-points flagged saturated");
            CHECK(qa[4] <= p.q_max[4] && qa[1] >= p.q_min[1], "states stay in range");
            /* full solution of x: linear until t1, then the lag */
            sa_actuator_step(&p, qs, u, 5.0, qs, NULL);
            CHECK(close_to(qs[0], u[0] - R * tau * exp(-(5.0 - t1) / tau), 1e-12, 0.0), "rate limit then lag: %.17g",
                  qs[0]);
        }
    }
    {
        /* lag step response 1 - exp(-t/tau) (no rate limit) */
        sa_params pl = p;
        double ql[6], u[6];
        memcpy(ql, Q_START, sizeof ql);
        memcpy(u, ql, sizeof u);
        pl.rate_max[2] = 0.0;
        u[2] = 4.5;
        CHECK(u[2] <= pl.q_max[2] && u[2] != Q_START[2], "scenario: a step inside the range");
        for (n = 1; n <= 20; ++n) {
            sa_actuator_step(&pl, ql, u, 0.02, ql, NULL);
            CHECK(close_to(ql[2], Q_START[2] + (u[2] - Q_START[2]) * (1.0 - exp(-0.02 * n / pl.tau[2])), 1e-12, 0.0),
                  "lag step response at step %d", n);
        }
    }
    {
        /* ideal actuators (tau = 0): state = clamped set-point, with and
         * without a rate limit (docs/model.md#kinematics and #actuator-dynamics) */
        sa_params pi = p;
        double qi[6], u[6], der[6];
        int sat[6];
        memcpy(qi, Q_START, sizeof qi);
        memcpy(u, qi, sizeof u);
        pi.tau[2] = 0.0;            /* default rate limit 20 N/s: ignored */
        pi.tau[3] = 0.0;
        pi.rate_max[3] = 0.0;
        pi.tau[4] = 0.0;
        u[2] = 4.5;
        u[3] = 3.0;
        u[4] = 8.0;                 /* clamped to q_max[5] */
        sa_actuator_step(&pi, qi, u, 0.02, qi, sat);
        CHECK(qi[2] == 4.5 && !sat[2], "ideal actuator jumps to the set-point despite the rate limit: %.17g", qi[2]);
        CHECK(qi[3] == 3.0 && !sat[3], "ideal actuator without rate limit jumps to the set-point");
        CHECK(u[4] > pi.q_max[4] && qi[4] == pi.q_max[4] && sat[4], "ideal actuator: clamped set-point, saturated");
        sa_actuator_derivative(&pi, qi, u, der, sat);
        CHECK(der[2] == 0.0 && der[3] == 0.0 && der[4] == 0.0, "ideal actuators: der = 0");
    }
    {
        /* derivative and its directional derivative */
        double qd[6], u[6], der[6], dd[6];
        const double dq[6] = {1, 1, 1, 1, 1, 1}, du[6] = {0, 0, 0, 0, 0, 0}, dq0[6] = {0, 0, 0, 0, 0, 0},
                     du1[6] = {1, 1, 1, 1, 1, 1};
        int sat[6];
        memcpy(qd, Q_START, sizeof qd);
        memcpy(u, qd, sizeof u);
        u[0] = qd[0] + 3.0 * p.rate_max[0] * p.tau[0];   /* rate-limited */
        u[2] = qd[2] + 0.5 * p.rate_max[2] * p.tau[2];   /* lag */
        u[4] = p.q_max[4] + 4.0;                          /* clamped to q_max[5], rate-limited */
        u[5] = qd[5] + 0.1 * p.rate_max[5] * p.tau[5];   /* lag */
        sa_actuator_derivative(&p, qd, u, der, sat);
        CHECK(der[0] == p.rate_max[0] && sat[0], "rate-limited derivative");
        CHECK(close_to(der[2], (u[2] - qd[2]) / p.tau[2], 1e-14, 0.0) && !sat[2], "lag derivative");
        CHECK(p.q_max[4] - qd[4] > p.rate_max[4] * p.tau[4], "scenario: clamped set-point still rate-limited");
        CHECK(der[4] == p.rate_max[4] && sat[4], "clamped and rate-limited derivative");
        sa_actuator_derivative_dir(&p, qd, u, dq, du, dd);
        CHECK(dd[0] == 0.0 && dd[4] == 0.0, "d der / d q = 0 where rate-limited");
        CHECK(dd[2] == -1.0 / p.tau[2] && dd[5] == -1.0 / p.tau[5], "d der / d q = -1/tau");
        sa_actuator_derivative_dir(&p, qd, u, dq0, du1, dd);
        CHECK(dd[2] == 1.0 / p.tau[2] && dd[0] == 0.0 && dd[4] == 0.0, "d der / d u = 1/tau, 0 where limited");
        qd[4] = p.q_max[4] - 0.01 * p.rate_max[4] * p.tau[4]; /* clamped, not rate-limited */
        sa_actuator_derivative_dir(&p, qd, u, dq0, du1, dd);
        CHECK(dd[4] == 0.0, "d der / d u = 0 where clamped");
    }

    /* validation messages */
    {
        char msg[256];
        sa_params b = p;
        double qq[6];
        CHECK(sa_check_value("r", 0, -0.1, msg, sizeof msg) && strcmp(msg, "r = -0.1 must be > 0") == 0, "message: %s", msg);
        CHECK(sa_check_value("tau", 3, -1.0, msg, sizeof msg) && strstr(msg, "tau[3] = -1"), "message: %s", msg);
        CHECK(sa_check_value("p0", 0, NAN, msg, sizeof msg) && strstr(msg, "p0 = "), "message: %s", msg);
        CHECK(!sa_check_value("tau", 1, 0.0, msg, sizeof msg) && !sa_check_value("rate_max", 1, 0.0, msg, sizeof msg),
              "tau = 0 and rate_max = 0 are valid");
        CHECK(sa_check_value("E", 0, 0.0, msg, sizeof msg) && sa_check_value("l0", 0, INFINITY, msg, sizeof msg),
              "E = 0 and l0 = inf rejected");
        CHECK(!sa_check_params(&p, msg, sizeof msg), "defaults valid");
        b.q_min[2] = 6.0;
        CHECK(sa_check_params(&b, msg, sizeof msg) && strstr(msg, "q_min[3] = 6") && strstr(msg, "q_max[3] = 5"),
              "message: %s", msg);
        memcpy(qq, Q_START, sizeof qq);
        qq[1] = 2.0;
        CHECK(sa_check_start(&p, qq, msg, sizeof msg) && strstr(msg, "q[2] = 2"), "message: %s", msg);
        b = p;
        b.tau[4] = 0.0;
        CHECK(sa_check_model_exchange(&b, msg, sizeof msg) && strstr(msg, "tau[5] = 0"), "message: %s", msg);
    }
}

/* ------------------------------------------------------------------------ */
/* FMI scenarios                                                             */
/* ------------------------------------------------------------------------ */

/* a CS or ME instance in its first mode after initialisation */
static int ready(H *h, const char *name, int cs)
{
    if (!h_new(h, name, cs, 0))
        return 0;
    if (h_init(h) != ST_OK || h_exit(h) != ST_OK)
        return 0;
    return 1;
}

static void all_outputs(H *h, double out[SOFTARM_N_FLOAT64])
{
    CHECK(h_get(h, SOFTARM_VR_q, SOFTARM_SIZE_q, out + SOFTARM_VR_q) == ST_OK, "get q");
    CHECK(h_get(h, SOFTARM_VR_kappa, 1, out + SOFTARM_VR_kappa) == ST_OK, "get kappa");
    CHECK(h_get(h, SOFTARM_VR_phi, 1, out + SOFTARM_VR_phi) == ST_OK, "get phi");
    CHECK(h_get(h, SOFTARM_VR_length, 1, out + SOFTARM_VR_length) == ST_OK, "get length");
    CHECK(h_get(h, SOFTARM_VR_x_tip, 3, out + SOFTARM_VR_x_tip) == ST_OK, "get x_tip");
    CHECK(h_get(h, SOFTARM_VR_t_tip, 3, out + SOFTARM_VR_t_tip) == ST_OK, "get t_tip");
    CHECK(h_get(h, SOFTARM_VR_J, SOFTARM_SIZE_J, out + SOFTARM_VR_J) == ST_OK, "get J");
    CHECK(h_get(h, SOFTARM_VR_body, SOFTARM_SIZE_body, out + SOFTARM_VR_body) == ST_OK, "get body");
    CHECK(h_get(h, SOFTARM_VR_der_q, 6, out + SOFTARM_VR_der_q) == ST_OK, "get der(q)");
}

static void test_cs_outputs(void)
{
    H h;
    sa_params p;
    sa_kin k;
    double out[SOFTARM_N_FLOAT64], pv[4];
    const double cmd[6] = {0.3, -0.02, 0.2, 2.5, 1.0, 1.5e5};
    int n, c, j, sat[6];

    default_params(&p);
    CHECK(ready(&h, "cs-outputs", 1), "CS instance ready");
    CHECK(h_get(&h, SOFTARM_VR_r, 1, pv) == ST_OK && pv[0] == START[SOFTARM_VR_r], "start value r");
    CHECK(h_get(&h, SOFTARM_VR_q, 6, out) == ST_OK && memcmp(out, Q_START, 6 * sizeof(double)) == 0, "start value q");
    CHECK(h_getb(&h, SOFTARM_VR_saturated, 6, sat) == ST_OK && !sat[0] && !sat[5], "not saturated at start");
    CHECK(h_set(&h, SOFTARM_VR_q_cmd, 6, cmd) == ST_OK, "set q_cmd");
    for (n = 0; n < 25; ++n) {
        CHECK(h_step(&h, n * 0.02, 0.02) == ST_OK, "doStep %d", n);
        all_outputs(&h, out);
        sa_kinematics(&p, out + SOFTARM_VR_q, &k);
        CHECK(out[SOFTARM_VR_kappa] == k.kappa && out[SOFTARM_VR_phi] == k.phi && out[SOFTARM_VR_length] == k.length,
              "FMU outputs = model.h outputs");
        for (c = 0; c < 3; ++c) {
            CHECK(out[SOFTARM_VR_x_tip + c] == k.x_tip[c] && out[SOFTARM_VR_t_tip + c] == k.t_tip[c], "x_tip, t_tip");
            for (j = 0; j < 6; ++j)
                CHECK(out[SOFTARM_VR_J + 6 * c + j] == k.J[c][j], "J row-major");
        }
        for (j = 0; j < SA_NBODY; ++j)
            for (c = 0; c < 3; ++c)
                CHECK(out[SOFTARM_VR_body + 3 * j + c] == k.body[j][c], "body row-major");
    }
    CHECK(h_getb(&h, SOFTARM_VR_saturated, 6, sat) == ST_OK && sat[0] && !sat[5], "x still rate-limited, p not");
    /* 1 s in one step = 50 steps of 0.02 s, in two fresh instances */
    {
        H a, b;
        double qa[6], qb[6];
        const double u[6] = {0.3, -2.0, 4.5, 0.0, 7.0, 2.4e5};
        CHECK(ready(&a, "one-step", 1) && ready(&b, "fifty-steps", 1), "instances ready");
        CHECK(h_set(&a, SOFTARM_VR_q_cmd, 6, u) == ST_OK && h_set(&b, SOFTARM_VR_q_cmd, 6, u) == ST_OK, "set q_cmd");
        CHECK(h_step(&a, 0.0, 1.0) == ST_OK, "one step of 1 s");
        for (n = 0; n < 50; ++n)
            CHECK(h_step(&b, n * 0.02, 0.02) == ST_OK, "step of 0.02 s");
        h_get(&a, SOFTARM_VR_q, 6, qa);
        h_get(&b, SOFTARM_VR_q, 6, qb);
        for (j = 0; j < 6; ++j)
            CHECK(close_to(qa[j], qb[j], 1e-12, p.q_max[j] - p.q_min[j]), "FMU: 1 x 1 s = 50 x 0.02 s (q[%d])", j);
        h_free(&a);
        h_free(&b);
    }
    CHECK(h_terminate(&h) == ST_OK, "terminate");
    CHECK(h_get(&h, SOFTARM_VR_x_tip, 3, out) == ST_OK, "get after terminate");
    log_clear();
    CHECK(h_step(&h, 0.5, 0.02) == ST_ERROR && log_has("Illegal call sequence"), "doStep after terminate");
    h_free(&h);
}

/* A parameter p_vr[elem] = bad is rejected when set, logged naming it, not stored. */
static void expect_rejected(unsigned vr, unsigned size, unsigned elem, double bad, const char *name)
{
    H h;
    double defaults[SOFTARM_N_FLOAT64], after[SOFTARM_N_FLOAT64];
    CHECK(h_new(&h, "rejects", 1, 0), "instantiate");
    CHECK(h_init(&h) == ST_OK, "enter init");
    CHECK(h_get(&h, vr, size, defaults) == ST_OK, "get %s", name);
    log_clear();
    CHECK(h_set_elem(&h, vr, size, defaults, elem, bad) == ST_ERROR, "setting %s = %g is an error", name, bad);
    CHECK(log_has(name) && LOG.n_errors >= 1, "error message names %s: %s", name, LOG.text);
    CHECK(h_get(&h, vr, size, after) == ST_OK && memcmp(after, defaults, size * sizeof(double)) == 0,
          "%s not stored (readable in the Error state)", name);
    CHECK(h_exit(&h) == ST_ERROR, "the error is sticky");
    CHECK(h_reset(&h) == ST_OK && h_init(&h) == ST_OK && h_exit(&h) == ST_OK, "reset leaves the Error state");
    h_free(&h);
}

static void test_errors(void)
{
    H h;
    double v[SOFTARM_N_FLOAT64];
    int j;

    /* doStep before initialisation */
    CHECK(h_new(&h, "early", 1, 0), "instantiate");
    log_clear();
    CHECK(h_step(&h, 0.0, 0.02) == ST_ERROR, "doStep before initialisation is an error");
    CHECK(log_has("Illegal call sequence") && log_has("DoStep"), "logged: %s", LOG.text);
    CHECK(h_init(&h) == ST_ERROR, "the Error state is sticky");
    CHECK(h_reset(&h) == ST_OK && h_init(&h) == ST_OK && h_exit(&h) == ST_OK, "reset, then a normal start");
    CHECK(h_step(&h, 0.0, 0.02) == ST_OK, "doStep after reset");
    h_free(&h);

    /* invalid parameter values at set time */
    expect_rejected(SOFTARM_VR_r, 1, 0, -0.1, "r = -0.1 must be > 0");
    expect_rejected(SOFTARM_VR_r, 1, 0, 0.0, "r = 0");
    expect_rejected(SOFTARM_VR_E, 1, 0, 0.0, "E = 0");
    expect_rejected(SOFTARM_VR_E, 1, 0, -5.0, "E = -5");
    expect_rejected(SOFTARM_VR_l0, 1, 0, -0.5, "l0 = -0.5");
    expect_rejected(SOFTARM_VR_l0, 1, 0, 0.0, "l0 = 0");
    expect_rejected(SOFTARM_VR_p0, 1, 0, NAN, "p0 = ");
    expect_rejected(SOFTARM_VR_tau, 6, 2, -0.5, "tau[3] = -0.5");
    expect_rejected(SOFTARM_VR_rate_max, 6, 1, -1.0, "rate_max[2] = -1");
    expect_rejected(SOFTARM_VR_q_min, 6, 0, -INFINITY, "q_min[1] = ");
    expect_rejected(SOFTARM_VR_q_max, 6, 5, NAN, "q_max[6] = ");
    expect_rejected(SOFTARM_VR_q_cmd, 6, 3, NAN, "q_cmd[4] = ");
    expect_rejected(SOFTARM_VR_q_cmd, 6, 0, INFINITY, "q_cmd[1] = inf");
    expect_rejected(SOFTARM_VR_q, 6, 2, NAN, "q[3] = ");

    /* q_min > q_max: accepted element by element, rejected at exitInitializationMode */
    CHECK(h_new(&h, "range", 1, 0) && h_init(&h) == ST_OK, "instantiate");
    h_get(&h, SOFTARM_VR_q_min, 6, v);
    CHECK(h_set_elem(&h, SOFTARM_VR_q_min, 6, v, 2, 6.0) == ST_OK, "q_min[3] = 6 stored");
    log_clear();
    CHECK(h_exit(&h) == ST_ERROR && log_has("q_min[3] = 6") && log_has("q_max[3] = 5"), "exitInit: %s", LOG.text);
    CHECK(h_step(&h, 0.0, 0.02) == ST_ERROR, "no stepping in the Error state");
    h_free(&h);

    /* start value of q outside the range */
    CHECK(h_new(&h, "start", 1, 0) && h_init(&h) == ST_OK, "instantiate");
    CHECK(h_set_elem(&h, SOFTARM_VR_q, 6, Q_START, 1, 1.5) == ST_OK, "q[2] = 1.5 stored");
    log_clear();
    CHECK(h_exit(&h) == ST_ERROR && log_has("q[2] = 1.5"), "exitInit: %s", LOG.text);
    h_free(&h);

    /* setting a fixed parameter, an output or a calculated variable after initialisation */
    CHECK(ready(&h, "fixed", 1), "ready");
    {
        double tau[6];
        const double x3[3] = {0, 0, 0};
        h_get(&h, SOFTARM_VR_tau, 6, tau);
        log_clear();
        CHECK(h_set_elem(&h, SOFTARM_VR_tau, 6, tau, 1, 0.2) == ST_ERROR, "set fixed parameter after init");
        /* FMI 3.0 transfers the whole array: the message names the variable
         * and the element that actually changed, not the first one */
        CHECK(log_has("tau[2]") && !log_has("tau[1]"), "message names tau[2]: %s", LOG.text);
#if SA_DRIVER_FMI == 3
        CHECK(log_has("fixed parameter tau (value reference") && log_has("tau[2] = 0.2 (current value"),
              "message names the array and the changed element: %s", LOG.text);
        CHECK(h_reset(&h) == ST_OK && h_init(&h) == ST_OK && h_exit(&h) == ST_OK, "reset");
        log_clear();
        CHECK(h_set(&h, SOFTARM_VR_tau, 6, tau) == ST_ERROR && log_has("fixed parameter tau ")
                  && log_has("all 6 values equal the current ones") && !log_has("tau["),
              "unchanged array: the variable is named: %s", LOG.text);
        CHECK(h_reset(&h) == ST_OK && h_init(&h) == ST_OK && h_exit(&h) == ST_OK, "reset");
        {
            double qs[6];
            memcpy(qs, Q_START, sizeof qs);
            qs[4] += 1.0;
            log_clear();
            CHECK(h_set(&h, SOFTARM_VR_q, 6, qs) == ST_ERROR && log_has("state q ") && log_has("q[5] = ")
                      && !log_has("q[1]"), "state start after init names q and q[5]: %s", LOG.text);
        }
#endif
        CHECK(h_reset(&h) == ST_OK && h_init(&h) == ST_OK, "reset");
        log_clear();
        CHECK(h_set(&h, SOFTARM_VR_x_tip, 3, x3) == ST_ERROR && log_has("x_tip"), "set an output: %s", LOG.text);
        CHECK(h_reset(&h) == ST_OK && h_init(&h) == ST_OK, "reset");
        log_clear();
        CHECK(h_set(&h, SOFTARM_VR_der_q, 6, Q_START) == ST_ERROR && log_has("der(q"), "set der(q): %s", LOG.text);
        CHECK(h_reset(&h) == ST_OK && h_init(&h) == ST_OK && h_exit(&h) == ST_OK, "reset");
        log_clear();
        CHECK(h_set(&h, SOFTARM_VR_q, 6, Q_START) == ST_ERROR && log_has(SA_DRIVER_FMI == 2 ? "state q[1]" : "state q "),
              "set state start after init: %s", LOG.text);
    }
    h_free(&h);

    /* NULL pointers, unknown value references, NULL instance */
    CHECK(ready(&h, "pointers", 1), "ready");
    log_clear();
#if SA_DRIVER_FMI == 2
    {
        fmi2ValueReference bad = 9999, zero = 0, b0 = SOFTARM_VR_BOOLEAN0;
        fmi2Boolean bv = fmi2True;
        fmi2Integer iv = 0;
        CHECK(fmi2GetReal(h.c, NULL, 1, v) == fmi2Error && log_has("NULL"), "NULL vr[]");
        CHECK(fmi2Reset(h.c) == fmi2OK && h_init(&h) == ST_OK && h_exit(&h) == ST_OK, "reset");
        CHECK(fmi2GetReal(h.c, &bad, 1, NULL) == fmi2Error, "NULL value[]");
        fmi2Reset(h.c), h_init(&h), h_exit(&h);
        log_clear();
        CHECK(fmi2GetReal(h.c, &bad, 1, v) == fmi2Error && log_has("9999"), "unknown VR: %s", LOG.text);
        fmi2Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi2GetReal(h.c, &zero, 1, v) == fmi2Error, "VR 0 (time) is not an FMI 2.0 variable");
        fmi2Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi2GetReal(h.c, &b0, 1, v) == fmi2Error, "Boolean VR through GetReal");
        fmi2Reset(h.c), h_init(&h), h_exit(&h);
        log_clear();
        CHECK(fmi2SetBoolean(h.c, &b0, 1, &bv) == fmi2Error && log_has("saturated[1]"), "set saturated: %s", LOG.text);
        fmi2Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi2GetInteger(h.c, &zero, 1, &iv) == fmi2Error, "no Integer variables");
        fmi2Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi2GetReal(h.c, &bad, 0, v) == fmi2OK && fmi2GetInteger(h.c, NULL, 0, NULL) == fmi2OK, "nvr = 0 is fine");
        CHECK(fmi2GetFMUstate(h.c, NULL) == fmi2Error, "GetFMUstate(NULL)");
        fmi2Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi2SetFMUstate(h.c, NULL) == fmi2Error, "SetFMUstate(NULL)");
        fmi2Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi2DoStep(h.c, 0.0, -0.02, fmi2True) == fmi2Error, "negative step size");
        fmi2Reset(h.c), h_init(&h), h_exit(&h);
        log_clear();
        CHECK(fmi2DoStep(h.c, 3.0, 0.02, fmi2True) == fmi2Error && log_has("currentCommunicationPoint"),
              "wrong communication point: %s", LOG.text);
        fmi2Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi2SetTime(h.c, 1.0) == fmi2Error && log_has("Illegal call sequence"), "ME function on a CS instance");
        CHECK(fmi2GetReal(NULL, &zero, 1, v) == fmi2Error && fmi2DoStep(NULL, 0, 1, 0) == fmi2Error
                  && fmi2SetDebugLogging(NULL, 0, 0, NULL) == fmi2Error, "NULL instance");
        fmi2FreeInstance(NULL);
        CHECK(fmi2Instantiate("x", fmi2CoSimulation, "", "", NULL, 0, 0) == NULL, "NULL callbacks");
        log_clear();
        CHECK(fmi2Instantiate("", fmi2CoSimulation, "", "", &CALLBACKS, 0, 0) == NULL && log_has("instanceName"),
              "empty instance name");
        CHECK(fmi2Instantiate("x", (fmi2Type)7, "", "", &CALLBACKS, 0, 0) == NULL, "bad fmuType");
        CHECK(strcmp(fmi2GetVersion(), "2.0") == 0 && strcmp(fmi2GetTypesPlatform(), "default") == 0, "version strings");
        fmi2Reset(h.c), h_init(&h), h_exit(&h);
        {
            fmi2Real t = -1.0;
            fmi2Boolean term = fmi2True;
            fmi2Status s = fmi2OK;
            CHECK(h_step(&h, 0.0, 0.25) == ST_OK && fmi2GetRealStatus(h.c, fmi2LastSuccessfulTime, &t) == fmi2OK
                      && t == 0.25, "last successful time");
            CHECK(fmi2GetBooleanStatus(h.c, fmi2Terminated, &term) == fmi2OK && !term, "not terminated");
            CHECK(fmi2GetStatus(h.c, fmi2DoStepStatus, &s) == fmi2Discard, "no pending step");
            CHECK(fmi2CancelStep(h.c) == fmi2Error, "cancelStep not supported");
        }
    }
#else
    {
        fmi3ValueReference bad = 9999, zero = 0, b0 = SOFTARM_VR_BOOLEAN0, inner = SOFTARM_VR_q + 2, q = SOFTARM_VR_q;
        fmi3Boolean bv = fmi3True;
        fmi3Int32 iv = 0;
        double t = -1;
        CHECK(fmi3GetFloat64(h.c, NULL, 1, v, 1) == fmi3Error && log_has("NULL"), "NULL valueReferences[]");
        fmi3Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi3GetFloat64(h.c, &q, 1, NULL, 6) == fmi3Error, "NULL values[]");
        fmi3Reset(h.c), h_init(&h), h_exit(&h);
        log_clear();
        CHECK(fmi3GetFloat64(h.c, &bad, 1, v, 1) == fmi3Error && log_has("9999"), "unknown VR: %s", LOG.text);
        fmi3Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi3GetFloat64(h.c, &inner, 1, v, 1) == fmi3Error, "element VR inside an array is not an FMI 3.0 VR");
        fmi3Reset(h.c), h_init(&h), h_exit(&h);
        log_clear();
        CHECK(fmi3GetFloat64(h.c, &q, 1, v, 5) == fmi3Error && log_has("nValues"), "nValues mismatch: %s", LOG.text);
        fmi3Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi3GetFloat64(h.c, &zero, 1, &t, 1) == fmi3OK && t == 0.0, "time at VR 0");
        CHECK(h_step(&h, 0.0, 0.5) == ST_OK && fmi3GetFloat64(h.c, &zero, 1, &t, 1) == fmi3OK && t == 0.5, "time advances");
        log_clear();
        CHECK(fmi3SetFloat64(h.c, &zero, 1, &t, 1) == fmi3Error && log_has("time"), "time cannot be set");
        fmi3Reset(h.c), h_init(&h), h_exit(&h);
        log_clear();
        CHECK(fmi3SetBoolean(h.c, &b0, 1, &bv, 1) == fmi3Error && log_has("saturated[1]"), "set saturated: %s", LOG.text);
        fmi3Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi3GetInt32(h.c, &zero, 1, &iv, 1) == fmi3Error, "no Int32 variables");
        fmi3Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi3GetInt32(h.c, NULL, 0, NULL, 0) == fmi3OK, "nvr = 0 is fine");
        CHECK(fmi3GetFMUState(h.c, NULL) == fmi3Error, "GetFMUState(NULL)");
        fmi3Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi3DoStep(h.c, 0.0, NAN, fmi3True, NULL, NULL, NULL, NULL) == fmi3Error, "NaN step size");
        fmi3Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi3SetTime(h.c, 1.0) == fmi3Error && log_has("Illegal call sequence"), "ME function on a CS instance");
        fmi3Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi3EnterEventMode(h.c) == fmi3Error, "event mode not used");
        fmi3Reset(h.c), h_init(&h), h_exit(&h);
        CHECK(fmi3EnterConfigurationMode(h.c) == fmi3Error && fmi3Reset(h.c) == fmi3OK, "no configuration mode");
        CHECK(fmi3GetFloat64(NULL, &zero, 1, v, 1) == fmi3Error && fmi3Reset(NULL) == fmi3Error, "NULL instance");
        fmi3FreeInstance(NULL);
        log_clear();
        CHECK(fmi3InstantiateCoSimulation("", "", "", 0, 0, 0, 0, NULL, 0, &LOG, logger3, NULL) == NULL
                  && log_has("instanceName"), "empty instance name");
        CHECK(fmi3InstantiateScheduledExecution("x", "", "", 0, 0, &LOG, logger3, NULL, NULL, NULL) == NULL,
              "no scheduled execution");
        CHECK(strcmp(fmi3GetVersion(), "3.0") == 0, "version string");
    }
#endif
    h_free(&h);

    /* set-point NaN during the simulation; restoring a saved state continues */
    {
        H a, ref;
        void *s = NULL;
        double qa[6], qr[6], cmd[6];
        memcpy(cmd, Q_START, sizeof cmd);
        cmd[0] = 0.2;
        cmd[3] = 3.0;
        CHECK(ready(&a, "nan-setpoint", 1) && ready(&ref, "reference", 1), "ready");
        CHECK(h_set(&a, SOFTARM_VR_q_cmd, 6, cmd) == ST_OK && h_set(&ref, SOFTARM_VR_q_cmd, 6, cmd) == ST_OK, "set");
        for (j = 0; j < 10; ++j)
            CHECK(h_step(&a, j * 0.02, 0.02) == ST_OK && h_step(&ref, j * 0.02, 0.02) == ST_OK, "step");
        CHECK(h_get_state(&a, &s) == ST_OK && s != NULL, "save state");
        log_clear();
        CHECK(h_set_elem(&a, SOFTARM_VR_q_cmd, 6, cmd, 3, NAN) == ST_ERROR && log_has("q_cmd[4]"), "NaN set-point: %s",
              LOG.text);
        CHECK(h_step(&a, 0.2, 0.02) == ST_ERROR, "no stepping after the error");
        CHECK(h_set_state(&a, s) == ST_OK, "restore the saved state");
        for (j = 10; j < 20; ++j)
            CHECK(h_step(&a, j * 0.02, 0.02) == ST_OK && h_step(&ref, j * 0.02, 0.02) == ST_OK, "step after restore");
        h_get(&a, SOFTARM_VR_q, 6, qa);
        h_get(&ref, SOFTARM_VR_q, 6, qr);
        CHECK(memcmp(qa, qr, sizeof qa) == 0, "simulation continues as if the error had not happened");
        /* a fixed parameter set after init: the same recovery */
        log_clear();
        CHECK(h_set(&a, SOFTARM_VR_tau, 6, Q_START) == ST_ERROR && log_has("tau"), "fixed parameter: %s", LOG.text);
        CHECK(h_set_state(&a, s) == ST_OK && h_step(&a, 0.2, 0.02) == ST_OK, "restore and continue");
        CHECK(h_free_state(&a, &s) == ST_OK && s == NULL, "free state");
        h_free(&a);
        h_free(&ref);
    }
}

static void test_state(void)
{
    H a, b, me;
    void *s = NULL, *s2 = NULL, *s3 = NULL;
    double x1[SOFTARM_N_FLOAT64], x2[SOFTARM_N_FLOAT64], cmd[6];
    unsigned char *bytes;
    size_t n = 0;
    int j, sat1[6], sat2[6];

    memcpy(cmd, Q_START, sizeof cmd);
    cmd[0] = -0.4;
    cmd[2] = 5.0;
    cmd[5] = 2.2e5;
    CHECK(ready(&a, "state-a", 1), "ready");
    h_set(&a, SOFTARM_VR_q_cmd, 6, cmd);
    for (j = 0; j < 5; ++j)
        h_step(&a, j * 0.02, 0.02);
    CHECK(h_get_state(&a, &s) == ST_OK, "get state");
    for (j = 5; j < 15; ++j)
        h_step(&a, j * 0.02, 0.02);
    all_outputs(&a, x1);
    h_getb(&a, SOFTARM_VR_saturated, 6, sat1);
    CHECK(h_set_state(&a, s) == ST_OK, "set state");
    for (j = 5; j < 15; ++j)
        CHECK(h_step(&a, j * 0.02, 0.02) == ST_OK, "step from the restored state");
    all_outputs(&a, x2);
    h_getb(&a, SOFTARM_VR_saturated, 6, sat2);
    CHECK(memcmp(x1 + SOFTARM_VR_q, x2 + SOFTARM_VR_q, 6 * sizeof(double)) == 0
              && memcmp(x1 + SOFTARM_VR_J, x2 + SOFTARM_VR_J, 18 * sizeof(double)) == 0
              && memcmp(sat1, sat2, sizeof sat1) == 0, "replay from a saved state is identical");
    CHECK(h_get_state(&a, &s) == ST_OK, "get state into an existing one (reuse)");

    /* serialise, restore into a fresh instance */
    CHECK(h_ser_size(&a, s, &n) == ST_OK && n > 64, "serialised size %u", (unsigned)n);
    bytes = (unsigned char *)malloc(n);
    CHECK(bytes != NULL && h_serialize(&a, s, bytes, n) == ST_OK, "serialise");
    CHECK(h_new(&b, "state-b", 1, 0), "fresh instance");
    CHECK(h_deserialize(&b, bytes, n, &s2) == ST_OK && s2 != NULL, "deserialise");
    CHECK(h_set_state(&b, s2) == ST_OK, "restore into the fresh instance");
    for (j = 15; j < 30; ++j) {
        CHECK(h_step(&a, j * 0.02, 0.02) == ST_OK, "step a");
        CHECK(h_step(&b, j * 0.02, 0.02) == ST_OK, "step b (continues at the saved time)");
    }
    all_outputs(&a, x1);
    all_outputs(&b, x2);
    CHECK(memcmp(x1 + SOFTARM_VR_q, x2 + SOFTARM_VR_q, 72 * sizeof(double)) == 0, "fresh instance continues identically");

    /* wrong bytes */
    log_clear();
    CHECK(h_deserialize(&b, bytes, n - 1, &s3) == ST_ERROR && s3 == NULL && log_has("size"), "wrong size: %s", LOG.text);
    CHECK(h_reset(&b) == ST_OK, "reset");
    bytes[0] ^= 0xFF;
    log_clear();
    CHECK(h_deserialize(&b, bytes, n, &s3) == ST_ERROR && s3 == NULL && log_has("not a SoftArm FMU state"),
          "wrong magic: %s", LOG.text);
    bytes[0] ^= 0xFF;
    CHECK(h_reset(&b) == ST_OK, "reset");
    {
        /* a corrupted parameter inside an otherwise valid state */
        const double minus = -1.0;
        unsigned char *bad = (unsigned char *)malloc(n);
        size_t off = n; /* find the start value of r in the bytes */
        size_t i;
        const double r0 = START[SOFTARM_VR_r];
        memcpy(bad, bytes, n);
        for (i = 0; i + sizeof(double) <= n; ++i)
            if (memcmp(bad + i, &r0, sizeof r0) == 0) {
                off = i;
                break;
            }
        CHECK(off < n, "r found in the serialised bytes");
        if (off < n) {
            memcpy(bad + off, &minus, sizeof minus);
            log_clear();
            CHECK(h_deserialize(&b, bad, n, &s3) == ST_ERROR && log_has("r = -1"), "corrupted r: %s", LOG.text);
        }
        free(bad);
        CHECK(h_reset(&b) == ST_OK, "reset");
    }
    CHECK(h_deserialize(&b, NULL, n, &s3) == ST_ERROR, "NULL bytes");
    CHECK(h_reset(&b) == ST_OK, "reset");
    /* a Co-Simulation state does not restore into a Model Exchange instance */
    CHECK(h_new(&me, "state-me", 0, 0), "ME instance");
    log_clear();
    CHECK(h_deserialize(&me, bytes, n, &s3) == ST_ERROR && log_has("Co-Simulation"), "CS state into ME: %s", LOG.text);
    CHECK(h_set_state(&me, s) == ST_ERROR, "CS state pointer into ME");
    h_free(&me);

    free(bytes);
    CHECK(h_free_state(&a, &s) == ST_OK && h_free_state(&b, &s2) == ST_OK, "free states");
    h_free(&a);
    h_free(&b);
}

static void test_directional(int cs)
{
    H h;
    sa_params p;
    double q[6], v[6], out[SOFTARM_N_FLOAT64], d[SOFTARM_N_FLOAT64], ref[SOFTARM_N_FLOAT64];
    const double zero[6] = {0, 0, 0, 0, 0, 0};
    sa_kin dk, k;
    int n, j, c;

    default_params(&p);
    for (n = 0; n < 20; ++n) {
        random_q(&p, q);
        if (n % 5 == 0)
            q[3] = q[4] = q[2];
        CHECK(h_new(&h, "dirder", cs, 0) && h_init(&h) == ST_OK, "instantiate");
        CHECK(h_set(&h, SOFTARM_VR_q, 6, q) == ST_OK, "set start q");
        {
            double u[6];
            memcpy(u, q, sizeof u);
            u[0] += 0.3;   /* rate-limited */
            u[2] += (q[2] > 2.5) ? -1e-3 : 1e-3; /* lag */
            u[5] = 3e5;    /* clamped */
            CHECK(h_set(&h, SOFTARM_VR_q_cmd, 6, u) == ST_OK, "set q_cmd");
        }
        CHECK(h_exit(&h) == ST_OK, "exit init");
        all_outputs(&h, out);
        for (j = 0; j < 6; ++j)
            v[j] = (p.q_max[j] - p.q_min[j]) * (urand() - 0.5);
        sa_kinematics_dir(&p, q, v, &dk);
        sa_kinematics(&p, q, &k);
        /* every unknown along a state direction */
        CHECK(h_dirder(&h, SOFTARM_VR_x_tip, 3, SOFTARM_VR_q, v, d) == ST_OK, "dirder x_tip");
        for (c = 0; c < 3; ++c) {
            double jv = 0.0;
            for (j = 0; j < 6; ++j)
                jv += out[SOFTARM_VR_J + 6 * c + j] * v[j];
            CHECK(close_to(d[c], jv, 1e-13, fabs(v[0]) + fabs(v[1]) + 1e-3), "dx_tip = J v");
            CHECK(d[c] == dk.x_tip[c], "FMU dx_tip = model.h");
        }
        CHECK(h_dirder(&h, SOFTARM_VR_J, 18, SOFTARM_VR_q, v, d) == ST_OK, "dirder J");
        for (c = 0; c < 3; ++c)
            for (j = 0; j < 6; ++j)
                CHECK(d[6 * c + j] == dk.J[c][j], "FMU dJ = model.h");
        CHECK(h_dirder(&h, SOFTARM_VR_body, 33, SOFTARM_VR_q, v, d) == ST_OK && d[31] == dk.body[10][1], "dirder body");
        CHECK(h_dirder(&h, SOFTARM_VR_q, 6, SOFTARM_VR_q, v, d) == ST_OK && memcmp(d, v, sizeof v) == 0, "dq/dq = I");
        CHECK(h_dirder(&h, SOFTARM_VR_kappa, 1, SOFTARM_VR_q, v, d) == ST_OK && d[0] == dk.kappa, "dkappa");
        if (q[2] == q[3] && q[3] == q[4])
            CHECK(d[0] == 0.0, "dkappa = 0 when straight");
        CHECK(h_dirder(&h, SOFTARM_VR_x_tip, 3, SOFTARM_VR_q_cmd, v, d) == ST_OK && d[0] == 0.0 && d[2] == 0.0,
              "outputs do not depend on q_cmd instantly");
        /* der(q) */
        CHECK(h_dirder(&h, SOFTARM_VR_der_q, 6, SOFTARM_VR_q, v, d) == ST_OK, "dirder der(q) wrt q");
        CHECK(d[0] == 0.0 && close_to(d[2], -v[2] / p.tau[2], 1e-15, 0.0), "d der(q) / dq: %g %g", d[0], d[2]);
        CHECK(h_dirder(&h, SOFTARM_VR_der_q, 6, SOFTARM_VR_q_cmd, v, d) == ST_OK, "dirder der(q) wrt q_cmd");
        CHECK(d[0] == 0.0 && close_to(d[2], v[2] / p.tau[2], 1e-15, 0.0), "d der(q) / du");
        CHECK(d[5] == 0.0, "d der(p) / du = 0: set-point clamped (and rate-limited)");
        (void)zero;
        (void)ref;
        /* not a known / not an unknown */
        log_clear();
        CHECK(h_dirder(&h, SOFTARM_VR_x_tip, 3, SOFTARM_VR_tau, v, d) == ST_ERROR && log_has("tau"), "known tau: %s",
              LOG.text);
        CHECK(h_reset(&h) == ST_OK && h_init(&h) == ST_OK && h_exit(&h) == ST_OK, "reset");
        CHECK(h_dirder(&h, SOFTARM_VR_q_cmd, 6, SOFTARM_VR_q, v, d) == ST_ERROR, "unknown q_cmd rejected");
        h_free(&h);
    }
#if SA_DRIVER_FMI == 3
    /* adjoint = J^T seed */
    {
        fmi3ValueReference u = SOFTARM_VR_x_tip, kn = SOFTARM_VR_q;
        const double w[3] = {0.3, -1.2, 0.7};
        double adj[6];
        CHECK(ready(&h, "adjoint", cs), "ready");
        all_outputs(&h, out);
        CHECK(fmi3GetAdjointDerivative(h.c, &u, 1, &kn, 1, w, 3, adj, 6) == fmi3OK, "adjoint derivative");
        for (j = 0; j < 6; ++j) {
            double jt = 0.0;
            for (c = 0; c < 3; ++c)
                jt += out[SOFTARM_VR_J + 6 * c + j] * w[c];
            CHECK(close_to(adj[j], jt, 1e-13, 1e-12), "adjoint[%d] = (J^T w)", j);
        }
        CHECK(fmi3GetAdjointDerivative(h.c, &u, 1, &kn, 1, w, 2, adj, 6) == fmi3Error, "adjoint nSeed mismatch");
        h_free(&h);
    }
#endif
}

static void test_model_exchange(void)
{
    H me, cs;
    sa_params p;
    double x[6], dx[6], nom[6], ref[6], qcs[6], cmd[6];
    int j, sat[6];

    default_params(&p);
    CHECK(ready(&me, "me", 0), "ME ready (EventMode)");
    CHECK(h_enter_cont(&me) == ST_OK, "newDiscreteStates + enterContinuousTimeMode");
    CHECK(h_get_x(&me, x, 6) == ST_OK && memcmp(x, Q_START, sizeof x) == 0, "states = start q");
    CHECK(h_get_nominals(&me, nom, 6) == ST_OK, "nominals");
    for (j = 0; j < 6; ++j)
        CHECK(nom[j] == fmax(fabs(p.q_min[j]), fabs(p.q_max[j])), "nominal[%d] = max(|q_min|, |q_max|): %g", j, nom[j]);
    CHECK(h_get_dx(&me, dx, 6) == ST_OK && dx[0] == 0.0 && dx[5] == 0.0, "at rest");
    log_clear();
    CHECK(h_get_dx(&me, dx, 5) == ST_ERROR && log_has("nx"), "wrong nx: %s", LOG.text);
    h_free(&me);

    /* integrate the ME derivatives with RK4 and compare with CS's closed form */
    memcpy(cmd, Q_START, sizeof cmd);
    cmd[0] = 0.05;
    cmd[1] = -0.3;
    cmd[2] = 4.0;
    cmd[4] = 6.0;
    cmd[5] = 1.35e5;
    CHECK(ready(&me, "me-rk4", 0) && ready(&cs, "cs-closed", 1), "ready");
    CHECK(h_set(&me, SOFTARM_VR_q_cmd, 6, cmd) == ST_OK && h_set(&cs, SOFTARM_VR_q_cmd, 6, cmd) == ST_OK, "set q_cmd");
    memcpy(x, Q_START, sizeof x);
    {
        /* The driver is the importer: RK4 steps of at most 1 ms, stopping at the
         * FMU's time events, handling step events.  With constant inputs the
         * pattern of saturated changes only when a rate-limited ramp ends, at
         * t1 = (|u_c - q0| - R tau)/R (closed form, here from the start): every
         * change must come with a time event at exactly that time, none in
         * between, and saturated must stay frozen in Continuous-Time Mode. */
        const double h_max = 1e-3, t_end = 0.5;
        double t = 0.0, next_time = 0.0, t1[6], uc[6], ev[16], want[16];
        int defined = 0, n_ev = 0, n_want = 0, stored[6], now[6], enter = 0, clamped[6], k;
        for (j = 0; j < 6; ++j) {
            uc[j] = fmin(fmax(cmd[j], p.q_min[j]), p.q_max[j]);
            clamped[j] = uc[j] != cmd[j];
            t1[j] = (fabs(uc[j] - Q_START[j]) - p.rate_max[j] * p.tau[j]) / p.rate_max[j];
            if (t1[j] > 0.0 && t1[j] <= t_end)
                want[n_want++] = t1[j];
        }
        for (j = 0; j < n_want; ++j) /* ascending */
            for (k = j + 1; k < n_want; ++k)
                if (want[k] < want[j]) {
                    const double w = want[j];
                    want[j] = want[k];
                    want[k] = w;
                }
        CHECK(n_want >= 3, "scenario: several ramps end before %g s (%d)", t_end, n_want);
        CHECK(h_discrete(&me, &defined, &next_time) == ST_OK && h_cont(&me) == ST_OK, "event iteration, continuous-time mode");
        CHECK(h_getb(&me, SOFTARM_VR_saturated, 6, stored) == ST_OK, "saturated after initialisation");
        for (j = 0; j < 6; ++j)
            CHECK(stored[j] == (clamped[j] || t1[j] > 0.0), "saturated[%d] at t = 0: %d", j + 1, stored[j]);
        while (t < t_end - 1e-12) {
            double k1[6], k2[6], k3[6], k4[6], xt[6], h = fmin(h_max, t_end - t);
            int time_event = 0;
            if (defined && next_time <= t + h + 1e-12) { /* as close as rounding: the event */
                h = next_time - t;
                time_event = 1;
            }
            h_set_time(&me, t);
            h_set_x(&me, x, 6);
            h_get_dx(&me, k1, 6);
            for (j = 0; j < 6; ++j)
                xt[j] = x[j] + 0.5 * h * k1[j];
            h_set_time(&me, t + 0.5 * h);
            h_set_x(&me, xt, 6);
            h_get_dx(&me, k2, 6);
            for (j = 0; j < 6; ++j)
                xt[j] = x[j] + 0.5 * h * k2[j];
            h_set_x(&me, xt, 6);
            h_get_dx(&me, k3, 6);
            for (j = 0; j < 6; ++j)
                xt[j] = x[j] + h * k3[j];
            h_set_time(&me, t + h);
            h_set_x(&me, xt, 6);
            h_get_dx(&me, k4, 6);
            for (j = 0; j < 6; ++j)
                x[j] += h / 6.0 * (k1[j] + 2 * k2[j] + 2 * k3[j] + k4[j]);
            t = time_event ? next_time : t + h;
            CHECK(h_set_time(&me, t) == ST_OK && h_set_x(&me, x, 6) == ST_OK, "accepted step to t = %g", t);
            CHECK(h_getb(&me, SOFTARM_VR_saturated, 6, now) == ST_OK && memcmp(now, stored, sizeof now) == 0,
                  "saturated frozen in Continuous-Time Mode (t = %.17g)", t);
            CHECK(h_completed(&me, &enter) == ST_OK, "completed integrator step");
            CHECK(time_event || !enter, "constant inputs: no step event between time events (t = %.17g)", t);
            if (enter || time_event) {
                CHECK(h_enter_event(&me) == ST_OK && h_discrete(&me, &defined, &next_time) == ST_OK
                          && h_cont(&me) == ST_OK, "event at t = %g", t);
                if (n_ev < 16)
                    ev[n_ev] = t;
                ++n_ev;
                CHECK(h_getb(&me, SOFTARM_VR_saturated, 6, stored) == ST_OK, "saturated after the event");
                for (j = 0; j < 6; ++j)
                    CHECK(stored[j] == (clamped[j] || t < t1[j] - 1e-12), "saturated[%d] after the event at t = %.17g: %d",
                          j + 1, t, stored[j]);
                CHECK(!defined || next_time > t, "next time event after the current time");
            }
        }
        CHECK(n_ev == n_want, "%d events, %d rate-limited ramps end before %g s", n_ev, n_want, t_end);
        for (j = 0; j < n_ev && j < n_want && j < 16; ++j)
            CHECK(fabs(ev[j] - want[j]) <= 1e-12, "time event %d at %.17g, the ramp ends at %.17g", j, ev[j], want[j]);
    }
    CHECK(h_step(&cs, 0.0, 0.5) == ST_OK, "CS: one step of 0.5 s");
    h_get(&cs, SOFTARM_VR_q, 6, qcs);
    for (j = 0; j < 6; ++j)
        CHECK(close_to(x[j], qcs[j], 1e-6, p.q_max[j] - p.q_min[j]), "ME (RK4) = CS (closed form): q[%d] %.12g %.12g", j,
              x[j], qcs[j]);
    CHECK(h_getb(&me, SOFTARM_VR_saturated, 6, sat) == ST_OK && sat[4] && !sat[3], "ME saturated at the current point");
    {
        /* a state that changes the pattern: saturated stays frozen until the
         * step event, the event updates it and asks for the ramp's end */
        double xs[6], next_time = 0.0, t_now = 0.5;
        int before[6], after[6], enter = 0, defined = 0;
        memcpy(xs, x, sizeof xs);
        xs[3] = cmd[3] + 3.0 * p.rate_max[3] * p.tau[3]; /* f2 far from its set-point: rate-limited */
        CHECK(h_getb(&me, SOFTARM_VR_saturated, 6, before) == ST_OK && !before[3], "f2 not saturated before");
        CHECK(h_set_x(&me, xs, 6) == ST_OK && h_getb(&me, SOFTARM_VR_saturated, 6, after) == ST_OK
                  && memcmp(before, after, sizeof after) == 0, "new state: saturated unchanged in Continuous-Time Mode");
        CHECK(h_completed(&me, &enter) == ST_OK && enter, "step event: the pattern at the current point differs");
        CHECK(h_enter_event(&me) == ST_OK && h_getb(&me, SOFTARM_VR_saturated, 6, after) == ST_OK && after[3],
              "Event Mode: saturated[4] updated");
        CHECK(h_discrete(&me, &defined, &next_time) == ST_OK && defined
                  && close_to(next_time, t_now + 2.0 * p.tau[3], 1e-12, 0.0), "next time event %.17g", next_time);
        CHECK(h_cont(&me) == ST_OK && h_completed(&me, &enter) == ST_OK && !enter, "no further step event");
        memcpy(x, xs, sizeof x);
    }
    h_get(&me, SOFTARM_VR_x_tip, 3, ref);
    CHECK(isfinite(ref[0]) && isfinite(ref[2]), "ME outputs");
    CHECK(h_step(&me, 0.5, 0.1) == ST_ERROR && log_has("Illegal call sequence"), "doStep on an ME instance");
    h_free(&me);
    h_free(&cs);

    /* tau = 0 is not available in Model Exchange (named), but in Co-Simulation */
    {
        double tau[6];
        memcpy(tau, p.tau, sizeof tau);
        tau[3] = 0.0;
        CHECK(h_new(&me, "me-tau0", 0, 0) && h_init(&me) == ST_OK && h_set(&me, SOFTARM_VR_tau, 6, tau) == ST_OK, "tau[4] = 0");
        log_clear();
        CHECK(h_exit(&me) == ST_ERROR && log_has("tau[4] = 0") && log_has("Model Exchange"), "ME rejects tau = 0: %s",
              LOG.text);
        h_free(&me);
        CHECK(h_new(&cs, "cs-tau0", 1, 0) && h_init(&cs) == ST_OK && h_set(&cs, SOFTARM_VR_tau, 6, tau) == ST_OK
                  && h_exit(&cs) == ST_OK, "CS accepts tau = 0");
        memcpy(cmd, Q_START, sizeof cmd);
        cmd[3] = 4.0;
        CHECK(h_set(&cs, SOFTARM_VR_q_cmd, 6, cmd) == ST_OK && h_step(&cs, 0.0, 0.02) == ST_OK
                  && h_get(&cs, SOFTARM_VR_q, 6, x) == ST_OK && x[3] == 4.0 && x[2] == 0.5,
              "CS, tau = 0: state = set-point after one step (rate limit ignored)");
        h_free(&cs);
    }
    /* the ME state round trip */
    {
        void *s = NULL;
        double y[6];
        CHECK(ready(&me, "me-state", 0) && h_enter_cont(&me) == ST_OK, "ready");
        x[0] = 0.1;
        CHECK(h_set_x(&me, x, 6) == ST_OK && h_get_state(&me, &s) == ST_OK, "save");
        x[0] = 0.2;
        h_set_x(&me, x, 6);
        CHECK(h_set_state(&me, s) == ST_OK && h_get_x(&me, y, 6) == ST_OK && y[0] == 0.1, "restore ME state");
        x[1] = NAN;
        CHECK(h_set_x(&me, x, 6) == ST_ERROR, "NaN state rejected");
        CHECK(h_set_state(&me, s) == ST_OK && h_set_time(&me, 1.0) == ST_OK, "restore after error, continue");
        h_free_state(&me, &s);
        h_free(&me);
    }
}

static void test_logging(void)
{
    H h;
    const char *cats[2] = {"logEvents", "noSuchCategory"};
    const char *errs[1] = {"logStatusError"};
    double bad = -1.0;

    /* events only with loggingOn */
    log_clear();
    CHECK(ready(&h, "quiet", 1), "ready");
    CHECK(LOG.n_messages == 0, "no messages with loggingOn = false");
    h_free(&h);
    log_clear();
    CHECK(h_new(&h, "chatty", 1, 1) && h_init(&h) == ST_OK && h_exit(&h) == ST_OK, "ready with logging");
    CHECK(LOG.n_messages > 0 && log_has("logEvents"), "events logged with loggingOn = true");
    /* unknown categories are a warning */
    log_clear();
    CHECK(h_logging(&h, 1, 2, cats) == ST_WARNING && log_has("noSuchCategory"), "unknown category: %s", LOG.text);
    CHECK(h_step(&h, 0.0, 0.02) == ST_OK, "a warning is not sticky");
    /* errors are logged unless switched off */
    CHECK(h_logging(&h, 0, 1, errs) == ST_OK, "switch off logStatusError");
    log_clear();
    CHECK(h_set(&h, SOFTARM_VR_r, 1, &bad) == ST_ERROR && LOG.n_errors == 0, "error not logged when switched off");
    h_free(&h);
    /* a '%' in the instance name or message does not break printf-style loggers */
    log_clear();
    CHECK(h_new(&h, "per%scent%n", 1, 1) && h_init(&h) == ST_OK, "instance name with %%");
    CHECK(h_set(&h, SOFTARM_VR_E, 1, &bad) == ST_ERROR && log_has("E = -1"), "logged: %s", LOG.text);
    h_free(&h);
}

static void test_independence(void)
{
    H a, b;
    const double r2 = 0.03;
    double xa[3], xb[3], cmd[6];
    int j;
    CHECK(h_new(&a, "a", 1, 0) && h_new(&b, "b", 1, 0), "two instances");
    CHECK(h_init(&a) == ST_OK && h_init(&b) == ST_OK, "init both");
    CHECK(h_set(&b, SOFTARM_VR_r, 1, &r2) == ST_OK, "different r in b");
    CHECK(h_exit(&a) == ST_OK && h_exit(&b) == ST_OK, "exit both");
    memcpy(cmd, Q_START, sizeof cmd);
    cmd[4] = 4.0;
    h_set(&a, SOFTARM_VR_q_cmd, 6, cmd);
    h_set(&b, SOFTARM_VR_q_cmd, 6, cmd);
    for (j = 0; j < 20; ++j) {
        CHECK(h_step(&a, j * 0.05, 0.05) == ST_OK, "step a");
        CHECK(h_step(&b, j * 0.05, 0.05) == ST_OK, "step b");
    }
    h_get(&a, SOFTARM_VR_x_tip, 3, xa);
    h_get(&b, SOFTARM_VR_x_tip, 3, xb);
    CHECK(xa[0] > xb[0] && xb[0] > 0.0, "the stiffer arm (r = 0.03) bends less: %g vs %g", xa[0], xb[0]);
    /* an error in one instance leaves the other untouched */
    CHECK(h_step(&a, 0.0, 0.05) == ST_ERROR, "a fails (wrong time)");
    CHECK(h_step(&b, 1.0, 0.05) == ST_OK, "b continues");
    h_free(&a);
    h_free(&b);
}

int main(void)
{
    test_physics();
    test_cs_outputs();
    test_errors();
    test_state();
    test_directional(1);
    test_directional(0);
    test_model_exchange();
    test_logging();
    test_independence();
    printf("FMI %d driver: %d checks, %d failed\n", SA_DRIVER_FMI, n_checks, n_failed);
    return n_failed ? 1 : 0;
}
