/*
 * nav_fmu.c - SoftArmNav's CS_MODEL (see nav_fmu.h): variable table, start
 * values, set-time checks, parameter checks when initialisation ends, the step
 * (body mode: a start body touching an obstacle is an error of the first doStep).
 *
 * Parameters are checked twice: at set time (finite values, by cs_fmu.c;
 * counts within the capacity; codes known) and, all together, when
 * initialisation ends (the rules of softarm_fmu.controller: gains, plant
 * values, goals, obstacles).  Every message names the variable (element), e.g.
 *   fmi2ExitInitializationMode: K_v = -1 must be > 0
 *   fmi2SetInteger: n_obstacles = 20 exceeds the capacity of 16 obstacles
 */
#include <math.h>
#include <string.h>

#include "nav_fmu.h"

static const cs_var VARS[] = {NAV_VARIABLES(CS_VAR_ROW)};
static const double START_F64[NAV_N_FLOAT64] = NAV_START_FLOAT64;
static const int START_I32[NAV_N_INT32] = NAV_START_INT32;

#define DATA(in) ((nav_data *)(in)->data)

static void outputs_from_state(cs_instance *in)
{
    const nav_state *st = &DATA(in)->st;
    int j;
    for (j = 0; j < 6; ++j)
        in->f64[NAV_VR_q_cmd + j] = st->q_cmd[j];
    for (j = 0; j < 3; ++j) {
        in->f64[NAV_VR_xdot + j] = st->xdot[j];
        in->f64[NAV_VR_r_o + j] = st->r_o[j];
    }
    for (j = 0; j < NAV_MAX_GOALS; ++j)
        in->f64[NAV_VR_goal_time + j] = st->goal_time[j];
    for (j = 0; j < 3; ++j)
        in->f64[NAV_VR_body_point + j] = st->has_body ? st->body_point[j] : NAN;
    in->f64[NAV_VR_body_s] = st->has_body ? st->body_s : NAN;
    in->i32[NAV_VR_goal_index - NAV_VR_INT32_0] = st->goal_index;
    in->b[NAV_VR_done - NAV_VR_BOOLEAN0] = st->done;
    in->b[NAV_VR_sensed - NAV_VR_BOOLEAN0] = st->sensed;
}

/* After the storage got its start values: q_cmd = q0, no goal reached. */
static void reset(cs_instance *in)
{
    nav_state *st = &DATA(in)->st;
    int j;
    for (j = 0; j < 6; ++j)
        st->q_cmd[j] = in->f64[NAV_VR_q0 + j];
    for (j = 0; j < NAV_MAX_GOALS; ++j)
        st->goal_time[j] = -1.0;
    outputs_from_state(in);
}

/* q_cmd = q0 until the first step. */
static int get_float64(const cs_instance *in, const cs_var *v, unsigned elem, double *x)
{
    if (in->mode == CS_INIT_MODE && v->vr == NAV_VR_q_cmd) {
        *x = in->f64[NAV_VR_q0 + elem];
        return 1;
    }
    return 0;
}

static cs_status check_int32(cs_instance *in, const char *fn, const cs_var *var, unsigned elem, const char *nm, int v)
{
    const unsigned vr = var->vr + elem;
    if (vr == NAV_VR_n_goals && (v < 1 || v > NAV_MAX_GOALS))
        return cs_fail(in, "%s: n_goals = %d %s the capacity of %d goals (value not stored)", fn, v,
                       v < 1 ? "must be >= 1, within" : "exceeds", NAV_MAX_GOALS);
    if (vr == NAV_VR_n_obstacles && (v < 0 || v > NAV_MAX_OBSTACLES))
        return cs_fail(in, "%s: n_obstacles = %d %s the capacity of %d obstacles (value not stored)", fn, v,
                       v < 0 ? "must be >= 0, within" : "exceeds", NAV_MAX_OBSTACLES);
    if (var->vr == NAV_VR_obs_kind && (v < NAV_KIND_NONE || v > NAV_KIND_BOX))
        return cs_fail(in, "%s: %s = %d is not an obstacle kind (0 none, 1 sphere, 2 rectangle, 3 box)", fn, nm, v);
    if (vr == NAV_VR_field && v != NAV_FIELD_MFI && v != NAV_FIELD_EFP)
        return cs_fail(in, "%s: field = %d is not an avoidance field (0 MFI, 1 EFP)", fn, v);
    if (vr == NAV_VR_avoidance && v != NAV_AVOID_TIP && v != NAV_AVOID_BODY)
        return cs_fail(in, "%s: avoidance = %d is not an avoidance mode (0 tip, 1 body)", fn, v);
    if (vr == NAV_VR_safety && v != 0 && v != 1)
        return cs_fail(in, "%s: safety = %d must be 0 (safety layer off) or 1 (on)", fn, v);
    return CS_OK;
}

/* ---------------------------------------------------------------- parameters */

#define P(name) (in->f64[NAV_VR_##name])
#define PI32(name) (in->i32[NAV_VR_##name - NAV_VR_INT32_0])

/* The parameters into the nav_config, checked; CS_OK or the logged error. */
static cs_status load_config(cs_instance *in, const char *fn)
{
    nav_config *c = &DATA(in)->cfg;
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
            return cs_fail(in, "%s: %s = %g must be > 0", fn, positive[i], in->f64[positive_vr[i]]);
    for (i = 0; i < sizeof nonneg / sizeof nonneg[0]; ++i)
        if (!(in->f64[nonneg_vr[i]] >= 0))
            return cs_fail(in, "%s: %s = %g must be >= 0", fn, nonneg[i], in->f64[nonneg_vr[i]]);
    for (j = 0; j < 6; ++j)
        if (!(in->f64[NAV_VR_q_max + j] > in->f64[NAV_VR_q_min + j]))
            return cs_fail(in, "%s: need q_min[%d] < q_max[%d], got %g and %g", fn, j + 1, j + 1,
                            in->f64[NAV_VR_q_min + j], in->f64[NAV_VR_q_max + j]);
    if (!(P(f_max) > P(f_min)))
        return cs_fail(in, "%s: f_max = %g must exceed f_min = %g", fn, P(f_max), P(f_min));
    n = sqrt(in->f64[NAV_VR_r_ref] * in->f64[NAV_VR_r_ref] + in->f64[NAV_VR_r_ref + 1] * in->f64[NAV_VR_r_ref + 1]
             + in->f64[NAV_VR_r_ref + 2] * in->f64[NAV_VR_r_ref + 2]);
    if (!(fabs(n - 1.0) <= 1e-9))
        return cs_fail(in, "%s: r_ref = (%g, %g, %g) must be a unit vector (length %.12g)", fn,
                        in->f64[NAV_VR_r_ref], in->f64[NAV_VR_r_ref + 1], in->f64[NAV_VR_r_ref + 2], n);
    if (!(P(clearance_radius) >= 0 && P(clearance_radius) < P(r_l)))
        return cs_fail(in, "%s: clearance_radius = %g must be in [0, r_l = %g)", fn, P(clearance_radius), P(r_l));
    if (!(P(d_stop) >= 0))
        return cs_fail(in, "%s: d_stop = %g must be >= 0 (the safety layer's stop clearance, m)", fn, P(d_stop));
    if (!(P(k_safe) > 0))
        return cs_fail(in, "%s: k_safe = %g must be > 0 (the safety layer's approach gain, 1/s)", fn, P(k_safe));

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
    c->avoidance = PI32(avoidance);
    c->safety = PI32(safety);
    c->d_stop = P(d_stop);
    c->k_safe = P(k_safe);

    c->n_goals = PI32(n_goals);
    for (k = 0; k < c->n_goals; ++k) {
        for (j = 0; j < 3; ++j)
            c->goal_pos[k][j] = in->f64[NAV_VR_goal_pos + 3 * k + j];
        c->goal_tol[k] = in->f64[NAV_VR_goal_tol + k];
        if (!(c->goal_tol[k] > 0))
            return cs_fail(in, "%s: goal_tol[%d] = %g must be > 0", fn, k + 1, c->goal_tol[k]);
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
                return cs_fail(in, "%s: obs_radius[%d] = %g must be > 0 (obstacle %d is a sphere)", fn, k + 1,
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
                return cs_fail(in, "%s: obs_u[%d,:] must be a unit vector, length %g", fn, k + 1, nu);
            if (!(fabs(nv - 1.0) <= 1e-3))
                return cs_fail(in, "%s: obs_v[%d,:] must be a unit vector, length %g", fn, k + 1, nv);
            uv = u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
            if (!(fabs(uv) <= 1e-3))
                return cs_fail(in, "%s: obs_u[%d,:] and obs_v[%d,:] must be perpendicular, u.v = %g", fn, k + 1,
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
                return cs_fail(in, "%s: obs_size[%d,1:2] = (%g, %g) must be > 0 (obstacle %d is a rectangle)", fn,
                                k + 1, sz[0], sz[1], k + 1);
            o->h[0] = 0.5 * sz[0];
            o->h[1] = 0.5 * sz[1];
        } else if (o->kind == NAV_KIND_BOX) {
            if (!(sz[0] > 0) || !(sz[1] > 0) || !(sz[2] > 0))
                return cs_fail(in, "%s: obs_size[%d,:] = (%g, %g, %g) must be > 0 (obstacle %d is a box)", fn,
                                k + 1, sz[0], sz[1], sz[2], k + 1);
            for (j = 0; j < 3; ++j)
                o->h[j] = 0.5 * sz[j];
        } else {
            return cs_fail(in, "%s: obs_kind[%d] = %d: obstacle %d of n_obstacles = %d has no kind "
                            "(1 sphere, 2 rectangle, 3 box)", fn, k + 1, o->kind, k + 1, c->n_obstacles);
        }
    }
    nav_prepare(c);
    return CS_OK;
}

/* ---------------------------------------------------------------- life cycle */

static cs_status exit_init(cs_instance *in, const char *fn)
{
    if (load_config(in, fn) != CS_OK)
        return CS_ERROR;
    nav_reset(&DATA(in)->cfg, &DATA(in)->st);
    outputs_from_state(in);
    return CS_OK;
}

/* Every computed output of the step finite (no NaN / Inf passed on): else an error naming the first one,
 * and the outputs keep the previous step's values. */
static int outputs_finite(cs_instance *in, const char *fn, double t)
{
    const nav_state *st = &DATA(in)->st;
    static const char *const names[] = {"q_cmd", "xdot", "r_o", "body_point"};
    const double *vals[] = {st->q_cmd, st->xdot, st->r_o, st->body_point};
    const int sizes[] = {6, 3, 3, st->has_body ? 3 : 0};
    const int body = DATA(in)->cfg.avoidance == NAV_AVOID_BODY;
    int i, j;
    for (i = 0; i < 4; ++i)
        for (j = 0; j < sizes[i]; ++j)
            if (!isfinite(vals[i][j])) {
                cs_fail(in, "%s: the controller's output %s[%d] = %g computed from the inputs at t = %g is not "
                        "finite: inputs q, x_tip, J, kappa%s far outside the arm's range? (outputs keep the "
                        "previous step's values)", fn, names[i], j + 1, vals[i][j], t,
                        body ? ", phi, length, J_body" : "");
                return 0;
            }
    if (st->has_body && !isfinite(st->body_s)) {
        cs_fail(in, "%s: the controller's output body_s = %g computed from the inputs at t = %g is not finite",
                fn, st->body_s, t);
        return 0;
    }
    return 1;
}

static cs_status do_step(cs_instance *in, const char *fn, double t, double h)
{
    nav_data *d = DATA(in);
    const double dt = d->cfg.dt;
    if (!(fabs(h - dt) <= 1e-9 * dt))
        return cs_fail(in, "%s: communicationStepSize = %.17g differs from the control period dt = %.17g: "
                       "SoftArmNav computes one control period per step (set dt, or step by dt)", fn, h, dt);
    if (nav_step(&d->cfg, &d->st, &in->f64[NAV_VR_q], &in->f64[NAV_VR_x_tip], &in->f64[NAV_VR_J],
                 in->f64[NAV_VR_kappa], in->f64[NAV_VR_phi], in->f64[NAV_VR_length], &in->f64[NAV_VR_J_body])
        != NAV_STEP_OK) {
        static const char *const kinds[] = {"none", "sphere", "rectangle", "box"};
        const nav_state *st = &d->st;
        const nav_obstacle *o = &d->cfg.obs[st->start_obstacle];
        return cs_fail(in, "%s: the start body touches obstacle %d (obs_kind[%d] = %d, a %s centred at "
                       "(%.4g, %.4g, %.4g)): the arm's tube (radius %g m) is %.4g m from it at arc length %.4g m "
                       "(avoidance = 1, body mode, needs a start clear of every obstacle)", fn,
                       st->start_obstacle, st->start_obstacle + 1, o->kind, kinds[o->kind], o->c[0], o->c[1],
                       o->c[2], d->cfg.r, st->start_clearance, st->start_s);
    }
    if (!outputs_finite(in, fn, t))
        return CS_ERROR;
    outputs_from_state(in);
    return CS_OK;
}

const cs_model CS_MODEL = {
    "SoftArmNav",
    VARS, sizeof VARS / sizeof VARS[0],
    NAV_VR_time,
    NAV_N_FLOAT64,
    NAV_VR_INT32_0, NAV_N_INT32,
    NAV_VR_BOOLEAN0, NAV_N_BOOLEAN,
    START_F64, START_I32,
    sizeof(nav_data),
    reset,
    exit_init,
    do_step,
    NULL,
    check_int32,
    get_float64,
    "Float64, Int32 and Boolean",
};
