/*
 * nav_fmu.c - FMI-version-neutral glue of SoftArmNav (see nav_fmu.h).
 *
 * Parameters are checked twice: at set time (finite values; counts within the
 * capacity; codes known) and, all together, when initialisation ends (the
 * rules of softarm_fmu.controller: gains, plant values, goals, obstacles).
 * Every message names the variable (element), e.g.
 *   fmi2ExitInitializationMode: K_v = -1 must be > 0
 *   fmi2SetInteger: n_obstacles = 20 exceeds the capacity of 16 obstacles
 */
#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

#include "nav_fmu.h"

#define FLOAT64 NAV_T_FLOAT64
#define INT32 NAV_T_INT32
#define BOOLEAN NAV_T_BOOLEAN
#define PARAMETER NAV_C_PARAMETER
#define INPUT NAV_C_INPUT
#define OUTPUT NAV_C_OUTPUT
#define FIXED 0
#define CONTINUOUS 0
#define DISCRETE 0

#define ROW(cid, nm, vr, size, rows, cols, type, caus, var) {nm, vr, size, rows, cols, type, caus},
static const nav_var VARS[] = {NAV_VARIABLES(ROW)};
#undef ROW
static const nav_var TIME_VAR = {"time", NAV_VR_time, 1, 0, 0, NAV_T_FLOAT64, NAV_C_INDEPENDENT};
#define N_VARS (sizeof VARS / sizeof VARS[0])

static const double START_F64[NAV_N_FLOAT64] = NAV_START_FLOAT64;
static const int START_I32[NAV_N_INT32] = NAV_START_INT32;

const nav_var *nav_var_containing(unsigned vr, unsigned *elem)
{
    size_t i;
    if (vr == NAV_VR_time) {
        *elem = 0;
        return &TIME_VAR;
    }
    for (i = 0; i < N_VARS; ++i)
        if (vr >= VARS[i].vr && vr < VARS[i].vr + VARS[i].size) {
            *elem = vr - VARS[i].vr;
            return &VARS[i];
        }
    return NULL;
}

const nav_var *nav_var_at_base(unsigned vr)
{
    size_t i;
    if (vr == NAV_VR_time)
        return &TIME_VAR;
    for (i = 0; i < N_VARS; ++i)
        if (VARS[i].vr == vr)
            return &VARS[i];
    return NULL;
}

int nav_type_of(unsigned vr)
{
    unsigned e;
    const nav_var *v = nav_var_containing(vr, &e);
    return v ? v->type : -1;
}

/* "goal_pos[2,3]", "q0[1]", "K_v" (1-based, FMI 2.0 structured names) */
static void element_name(const nav_var *v, unsigned elem, char *buf, size_t n)
{
    if (v->rows == 0)
        snprintf(buf, n, "%s", v->name);
    else if (v->cols == 0)
        snprintf(buf, n, "%s[%u]", v->name, elem + 1);
    else
        snprintf(buf, n, "%s[%u,%u]", v->name, elem / v->cols + 1, elem % v->cols + 1);
}

/* ---------------------------------------------------------------- instance */

void nav_instance_init(nav_instance *in, int fmi_version, const char *name, nav_emit_fn emit, void *host)
{
    memset(in, 0, sizeof *in);
    in->fmi_version = fmi_version;
    in->emit = emit;
    in->host = host;
    in->log_warnings = in->log_errors = 1;
    snprintf(in->name, sizeof in->name, "%s", name ? name : "?");
    nav_instance_reset(in);
}

static void outputs_from_state(nav_instance *in)
{
    int j;
    for (j = 0; j < 6; ++j)
        in->f64[NAV_VR_q_cmd + j] = in->st.q_cmd[j];
    for (j = 0; j < 3; ++j) {
        in->f64[NAV_VR_xdot + j] = in->st.xdot[j];
        in->f64[NAV_VR_r_o + j] = in->st.r_o[j];
    }
    for (j = 0; j < NAV_MAX_GOALS; ++j)
        in->f64[NAV_VR_goal_time + j] = in->st.goal_time[j];
    in->i32[NAV_VR_goal_index - NAV_VR_INT32_0] = in->st.goal_index;
    in->b[NAV_VR_done - NAV_VR_BOOLEAN0] = in->st.done;
    in->b[NAV_VR_sensed - NAV_VR_BOOLEAN0] = in->st.sensed;
}

void nav_instance_reset(nav_instance *in)
{
    int j;
    memcpy(in->f64, START_F64, sizeof in->f64);
    memcpy(in->i32, START_I32, sizeof in->i32);
    memset(in->b, 0, sizeof in->b);
    memset(&in->cfg, 0, sizeof in->cfg);
    memset(&in->st, 0, sizeof in->st);
    for (j = 0; j < 6; ++j)
        in->st.q_cmd[j] = in->f64[NAV_VR_q0 + j];
    for (j = 0; j < NAV_MAX_GOALS; ++j)
        in->st.goal_time[j] = -1.0;
    outputs_from_state(in);
    in->mode = NAV_INSTANTIATED;
    in->time = 0.0;
}

const char *nav_mode_name(unsigned mode)
{
    switch (mode) {
    case NAV_INSTANTIATED: return "Instantiated";
    case NAV_INIT_MODE: return "InitializationMode";
    case NAV_STEP_MODE: return "StepMode";
    case NAV_TERMINATED: return "Terminated";
    case NAV_ERROR_MODE: return "Error";
    default: return "?";
    }
}

/* ---------------------------------------------------------------- logging */

static void vlog(nav_instance *in, nav_status st, const char *cat, const char *fmt, va_list ap)
{
    char buf[1024];
    if (!in->emit)
        return;
    vsnprintf(buf, sizeof buf, fmt, ap);
    in->emit(in->host, st, cat, buf);
}

nav_status nav_fail(nav_instance *in, const char *fmt, ...)
{
    va_list ap;
    if (in->log_errors) {
        va_start(ap, fmt);
        vlog(in, NAV_ERROR, NAV_LOG_ERROR, fmt, ap);
        va_end(ap);
    }
    in->mode = NAV_ERROR_MODE;
    return NAV_ERROR;
}

int nav_allowed(nav_instance *in, unsigned mask, const char *fn)
{
    if (in->mode & mask)
        return 1;
    nav_fail(in, "%s: Illegal call sequence: not allowed in %s", fn, nav_mode_name(in->mode));
    return 0;
}

nav_status nav_set_debug_logging(nav_instance *in, int on, size_t n, const char *const categories[])
{
    size_t i;
    if (n == 0) {
        in->log_warnings = in->log_errors = on ? 1 : 0;
        return NAV_OK;
    }
    for (i = 0; i < n; ++i) {
        if (!categories || !categories[i])
            return nav_fail(in, "SetDebugLogging: category %u is NULL", (unsigned)i);
        if (strcmp(categories[i], NAV_LOG_WARNING) == 0)
            in->log_warnings = on ? 1 : 0;
        else if (strcmp(categories[i], NAV_LOG_ERROR) == 0)
            in->log_errors = on ? 1 : 0;
        else
            return nav_fail(in, "SetDebugLogging: unknown log category '%s' (known: %s, %s)", categories[i],
                            NAV_LOG_WARNING, NAV_LOG_ERROR);
    }
    return NAV_OK;
}

/* ---------------------------------------------------------------- values */

static const nav_var *typed(nav_instance *in, const char *fn, unsigned vr, int type, unsigned *elem)
{
    static const char *const tn[] = {"Float64", "Int32", "Boolean"};
    const nav_var *v = nav_var_containing(vr, elem);
    if (!v) {
        nav_fail(in, "%s: unknown value reference %u", fn, vr);
        return NULL;
    }
    if (v->type != type) {
        nav_fail(in, "%s: value reference %u (%s) is %s, not %s", fn, vr, v->name, tn[v->type], tn[type]);
        return NULL;
    }
    return v;
}

#define MASK_GET (NAV_INIT_MODE | NAV_STEP_MODE | NAV_TERMINATED | NAV_ERROR_MODE)

/* Whether v may be set now (else logs and returns 0). */
static int settable(nav_instance *in, const char *fn, const nav_var *v, unsigned elem)
{
    char nm[64];
    element_name(v, elem, nm, sizeof nm);
    if (v->causality == NAV_C_PARAMETER) {
        if (in->mode & (NAV_INSTANTIATED | NAV_INIT_MODE))
            return 1;
        nav_fail(in, "%s: fixed parameter %s cannot be set in %s, only before exiting InitializationMode", fn,
                 nm, nav_mode_name(in->mode));
        return 0;
    }
    if (v->causality == NAV_C_INPUT) {
        if (in->mode & (NAV_INSTANTIATED | NAV_INIT_MODE | NAV_STEP_MODE))
            return 1;
        nav_fail(in, "%s: input %s cannot be set in %s", fn, nm, nav_mode_name(in->mode));
        return 0;
    }
    nav_fail(in, "%s: %s is %s and cannot be set", fn, nm, v->causality == NAV_C_OUTPUT ? "an output" : "the independent variable");
    return 0;
}

nav_status nav_get_float64(nav_instance *in, const char *fn, unsigned vr, double *v)
{
    unsigned e;
    const nav_var *var;
    if (!nav_allowed(in, MASK_GET, fn))
        return NAV_ERROR;
    if (!(var = typed(in, fn, vr, NAV_T_FLOAT64, &e)))
        return NAV_ERROR;
    if (var == &TIME_VAR)
        *v = in->time;
    else if (in->mode == NAV_INIT_MODE && var->vr == NAV_VR_q_cmd)
        *v = in->f64[NAV_VR_q0 + e]; /* q_cmd = q0 until the first step */
    else
        *v = in->f64[vr];
    return NAV_OK;
}

nav_status nav_set_float64(nav_instance *in, const char *fn, unsigned vr, double v)
{
    unsigned e;
    char nm[64];
    const nav_var *var;
    if (!nav_allowed(in, NAV_INSTANTIATED | NAV_INIT_MODE | NAV_STEP_MODE, fn))
        return NAV_ERROR;
    if (!(var = typed(in, fn, vr, NAV_T_FLOAT64, &e)) || !settable(in, fn, var, e))
        return NAV_ERROR;
    if (!isfinite(v)) {
        element_name(var, e, nm, sizeof nm);
        return nav_fail(in, "%s: %s = %g must be finite (value not stored)", fn, nm, v);
    }
    in->f64[vr] = v;
    return NAV_OK;
}

nav_status nav_get_int32(nav_instance *in, const char *fn, unsigned vr, int *v)
{
    unsigned e;
    if (!nav_allowed(in, MASK_GET, fn))
        return NAV_ERROR;
    if (!typed(in, fn, vr, NAV_T_INT32, &e))
        return NAV_ERROR;
    *v = in->i32[vr - NAV_VR_INT32_0];
    return NAV_OK;
}

nav_status nav_set_int32(nav_instance *in, const char *fn, unsigned vr, int v)
{
    unsigned e;
    char nm[64];
    const nav_var *var;
    if (!nav_allowed(in, NAV_INSTANTIATED | NAV_INIT_MODE | NAV_STEP_MODE, fn))
        return NAV_ERROR;
    if (!(var = typed(in, fn, vr, NAV_T_INT32, &e)) || !settable(in, fn, var, e))
        return NAV_ERROR;
    element_name(var, e, nm, sizeof nm);
    if (vr == NAV_VR_n_goals && (v < 1 || v > NAV_MAX_GOALS))
        return nav_fail(in, "%s: n_goals = %d %s the capacity of %d goals (value not stored)", fn, v,
                        v < 1 ? "must be >= 1, within" : "exceeds", NAV_MAX_GOALS);
    if (vr == NAV_VR_n_obstacles && (v < 0 || v > NAV_MAX_OBSTACLES))
        return nav_fail(in, "%s: n_obstacles = %d %s the capacity of %d obstacles (value not stored)", fn, v,
                        v < 0 ? "must be >= 0, within" : "exceeds", NAV_MAX_OBSTACLES);
    if (var->vr == NAV_VR_obs_kind && (v < NAV_KIND_NONE || v > NAV_KIND_BOX))
        return nav_fail(in, "%s: %s = %d is not an obstacle kind (0 none, 1 sphere, 2 rectangle, 3 box)", fn,
                        nm, v);
    if (vr == NAV_VR_field && v != NAV_FIELD_MFI && v != NAV_FIELD_EFP)
        return nav_fail(in, "%s: field = %d is not an avoidance field (0 MFI, 1 EFP)", fn, v);
    in->i32[vr - NAV_VR_INT32_0] = v;
    return NAV_OK;
}

nav_status nav_get_boolean(nav_instance *in, const char *fn, unsigned vr, int *v)
{
    unsigned e;
    if (!nav_allowed(in, MASK_GET, fn))
        return NAV_ERROR;
    if (!typed(in, fn, vr, NAV_T_BOOLEAN, &e))
        return NAV_ERROR;
    *v = in->b[vr - NAV_VR_BOOLEAN0];
    return NAV_OK;
}

nav_status nav_set_boolean(nav_instance *in, const char *fn, unsigned vr, int v)
{
    unsigned e;
    const nav_var *var;
    (void)v;
    if (!(var = typed(in, fn, vr, NAV_T_BOOLEAN, &e)))
        return NAV_ERROR;
    settable(in, fn, var, e); /* every Boolean is an output: logs the error */
    return NAV_ERROR;
}

/* ---------------------------------------------------------------- parameters */

#define P(name) (in->f64[NAV_VR_##name])
#define PI32(name) (in->i32[NAV_VR_##name - NAV_VR_INT32_0])

/* The parameters into in->cfg, checked; NAV_OK or the logged error. */
static nav_status load_config(nav_instance *in, const char *fn)
{
    nav_config *c = &in->cfg;
    static const char *const positive[] = {"r", "E", "l0", "K_v", "v_d", "r_l", "dt"};
    const unsigned positive_vr[] = {NAV_VR_r, NAV_VR_E, NAV_VR_l0, NAV_VR_K_v, NAV_VR_v_d, NAV_VR_r_l, NAV_VR_dt};
    static const char *const nonneg[] = {"K_omega", "c", "r_gl", "K_P", "K_D", "K_Pz", "K_Dz", "lambda", "c_e"};
    const unsigned nonneg_vr[] = {NAV_VR_K_omega, NAV_VR_c, NAV_VR_r_gl, NAV_VR_K_P, NAV_VR_K_D,
                                  NAV_VR_K_Pz, NAV_VR_K_Dz, NAV_VR_lambda, NAV_VR_c_e};
    size_t i;
    int j, k;
    double n;
    for (i = 0; i < sizeof positive / sizeof positive[0]; ++i)
        if (!(in->f64[positive_vr[i]] > 0))
            return nav_fail(in, "%s: %s = %g must be > 0", fn, positive[i], in->f64[positive_vr[i]]);
    for (i = 0; i < sizeof nonneg / sizeof nonneg[0]; ++i)
        if (!(in->f64[nonneg_vr[i]] >= 0))
            return nav_fail(in, "%s: %s = %g must be >= 0", fn, nonneg[i], in->f64[nonneg_vr[i]]);
    for (j = 0; j < 6; ++j)
        if (!(in->f64[NAV_VR_q_max + j] > in->f64[NAV_VR_q_min + j]))
            return nav_fail(in, "%s: need q_min[%d] < q_max[%d], got %g and %g", fn, j + 1, j + 1,
                            in->f64[NAV_VR_q_min + j], in->f64[NAV_VR_q_max + j]);
    if (!(P(f_max) > P(f_min)))
        return nav_fail(in, "%s: f_max = %g must exceed f_min = %g", fn, P(f_max), P(f_min));
    n = sqrt(in->f64[NAV_VR_r_ref] * in->f64[NAV_VR_r_ref] + in->f64[NAV_VR_r_ref + 1] * in->f64[NAV_VR_r_ref + 1]
             + in->f64[NAV_VR_r_ref + 2] * in->f64[NAV_VR_r_ref + 2]);
    if (!(fabs(n - 1.0) <= 1e-9))
        return nav_fail(in, "%s: r_ref = (%g, %g, %g) must be a unit vector (length %.12g)", fn,
                        in->f64[NAV_VR_r_ref], in->f64[NAV_VR_r_ref + 1], in->f64[NAV_VR_r_ref + 2], n);
    if (!(P(clearance_radius) >= 0 && P(clearance_radius) < P(r_l)))
        return nav_fail(in, "%s: clearance_radius = %g must be in [0, r_l = %g)", fn, P(clearance_radius), P(r_l));

    memset(c, 0, sizeof *c);
    c->r = P(r); c->E = P(E); c->p0 = P(p0); c->l0 = P(l0);
    for (j = 0; j < 6; ++j) {
        c->q_min[j] = in->f64[NAV_VR_q_min + j];
        c->q_max[j] = in->f64[NAV_VR_q_max + j];
        c->q0[j] = in->f64[NAV_VR_q0 + j];
    }
    c->K_omega = P(K_omega); c->K_v = P(K_v); c->c = P(c); c->v_d = P(v_d); c->r_gl = P(r_gl);
    c->r_l = P(r_l); c->K_P = P(K_P); c->K_D = P(K_D); c->K_Pz = P(K_Pz); c->K_Dz = P(K_Dz);
    c->lambda = P(lambda); c->c_e = P(c_e); c->dt = P(dt); c->f_min = P(f_min); c->f_max = P(f_max);
    for (j = 0; j < 3; ++j)
        c->r_ref[j] = in->f64[NAV_VR_r_ref + j];
    c->clearance_radius = P(clearance_radius);
    c->field = PI32(field);

    c->n_goals = PI32(n_goals);
    for (k = 0; k < c->n_goals; ++k) {
        for (j = 0; j < 3; ++j)
            c->goal_pos[k][j] = in->f64[NAV_VR_goal_pos + 3 * k + j];
        c->goal_tol[k] = in->f64[NAV_VR_goal_tol + k];
        if (!(c->goal_tol[k] > 0))
            return nav_fail(in, "%s: goal_tol[%d] = %g must be > 0", fn, k + 1, c->goal_tol[k]);
    }
    c->n_obstacles = PI32(n_obstacles);
    for (k = 0; k < c->n_obstacles; ++k) {
        nav_obstacle *o = &c->obs[k];
        const double *sz = &in->f64[NAV_VR_obs_size + 3 * k];
        o->kind = in->i32[NAV_VR_obs_kind - NAV_VR_INT32_0 + k];
        for (j = 0; j < 3; ++j)
            o->c[j] = in->f64[NAV_VR_obs_center + 3 * k + j];
        if (o->kind == NAV_KIND_SPHERE) {
            o->radius = in->f64[NAV_VR_obs_radius + k];
            if (!(o->radius > 0))
                return nav_fail(in, "%s: obs_radius[%d] = %g must be > 0 (obstacle %d is a sphere)", fn, k + 1,
                                o->radius, k + 1);
        } else if (o->kind == NAV_KIND_RECTANGLE) {
            double *u = o->u, *v = o->v, nu, nv, uv;
            for (j = 0; j < 3; ++j) {
                u[j] = in->f64[NAV_VR_obs_u + 3 * k + j];
                v[j] = in->f64[NAV_VR_obs_v + 3 * k + j];
            }
            nu = sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2]);
            nv = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
            if (!(fabs(nu - 1.0) <= 1e-3))
                return nav_fail(in, "%s: obs_u[%d,:] must be a unit vector, length %g", fn, k + 1, nu);
            if (!(fabs(nv - 1.0) <= 1e-3))
                return nav_fail(in, "%s: obs_v[%d,:] must be a unit vector, length %g", fn, k + 1, nv);
            uv = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
            if (!(fabs(uv) <= 1e-3))
                return nav_fail(in, "%s: obs_u[%d,:] and obs_v[%d,:] must be perpendicular, u.v = %g", fn, k + 1,
                                k + 1, uv);
            /* Used as given when orthonormal to 1e-12 (what softarm_fmu's Rectangle
             * passes); otherwise orthonormalised as Rectangle does. */
            if (fabs(nu - 1.0) > 1e-12 || fabs(nv - 1.0) > 1e-12 || fabs(uv) > 1e-12) {
                for (j = 0; j < 3; ++j)
                    u[j] = u[j] / nu;
                uv = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
                for (j = 0; j < 3; ++j)
                    v[j] = v[j] - uv * u[j];
                nv = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
                for (j = 0; j < 3; ++j)
                    v[j] = v[j] / nv;
            }
            if (!(sz[0] > 0) || !(sz[1] > 0))
                return nav_fail(in, "%s: obs_size[%d,1:2] = (%g, %g) must be > 0 (obstacle %d is a rectangle)", fn,
                                k + 1, sz[0], sz[1], k + 1);
            o->h[0] = 0.5 * sz[0];
            o->h[1] = 0.5 * sz[1];
        } else if (o->kind == NAV_KIND_BOX) {
            if (!(sz[0] > 0) || !(sz[1] > 0) || !(sz[2] > 0))
                return nav_fail(in, "%s: obs_size[%d,:] = (%g, %g, %g) must be > 0 (obstacle %d is a box)", fn,
                                k + 1, sz[0], sz[1], sz[2], k + 1);
            for (j = 0; j < 3; ++j)
                o->h[j] = 0.5 * sz[j];
        } else {
            return nav_fail(in, "%s: obs_kind[%d] = %d: obstacle %d of n_obstacles = %d has no kind "
                            "(1 sphere, 2 rectangle, 3 box)", fn, k + 1, o->kind, k + 1, c->n_obstacles);
        }
    }
    nav_prepare(c);
    return NAV_OK;
}

/* ---------------------------------------------------------------- life cycle */

nav_status nav_enter_init(nav_instance *in, const char *fn, double start_time)
{
    if (!nav_allowed(in, NAV_INSTANTIATED, fn))
        return NAV_ERROR;
    if (!isfinite(start_time))
        return nav_fail(in, "%s: startTime = %g must be finite", fn, start_time);
    in->time = start_time;
    in->mode = NAV_INIT_MODE;
    return NAV_OK;
}

nav_status nav_exit_init(nav_instance *in, const char *fn)
{
    if (!nav_allowed(in, NAV_INIT_MODE, fn))
        return NAV_ERROR;
    if (load_config(in, fn) != NAV_OK)
        return NAV_ERROR;
    nav_reset(&in->cfg, &in->st);
    outputs_from_state(in);
    in->mode = NAV_STEP_MODE;
    return NAV_OK;
}

nav_status nav_do_step(nav_instance *in, const char *fn, double t, double h)
{
    const double dt = in->cfg.dt;
    if (!nav_allowed(in, NAV_STEP_MODE, fn))
        return NAV_ERROR;
    if (!(fabs(h - dt) <= 1e-9 * dt))
        return nav_fail(in, "%s: communicationStepSize = %.17g differs from the control period dt = %.17g: "
                        "SoftArmNav computes one control period per step (set dt, or step by dt)", fn, h, dt);
    nav_step(&in->cfg, &in->st, &in->f64[NAV_VR_q], &in->f64[NAV_VR_x_tip], &in->f64[NAV_VR_J],
             in->f64[NAV_VR_kappa]);
    outputs_from_state(in);
    in->time = t + h;
    return NAV_OK;
}

nav_status nav_terminate(nav_instance *in, const char *fn)
{
    if (!nav_allowed(in, NAV_INIT_MODE | NAV_STEP_MODE, fn))
        return NAV_ERROR;
    in->mode = NAV_TERMINATED;
    return NAV_OK;
}
