/*
 * model.c - SoftArm physics: kinematics, exact Jacobian and its directional
 * derivative (hyper-dual numbers), actuator dynamics (closed form) and
 * parameter validation.  See model.h for the equations.  No FMI here.
 */
#include "model.h"
#include "format.h"
#include "hyperdual.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define SA_PI 3.14159265358979323846
#define SA_SQRT3_2 0.86602540378443864676 /* sqrt(3)/2 */

/* cos(2 pi i/3), sin(2 pi i/3) for tendons i = 1, 2, 3, exact values. */
static const double TENDON_C[3] = {-0.5, -0.5, 1.0};
static const double TENDON_S[3] = {SA_SQRT3_2, -SA_SQRT3_2, 0.0};

/* ------------------------------------------------------------------------ */
/* Shape functions of s = theta^2                                            */
/* ------------------------------------------------------------------------ */

/* Below S_SERIES the Taylor series are used: at s = 2 the 16th term is below
 * 1e-30 relative, and the alternating sums lose at most a factor ~4 to
 * cancellation.  Above, the closed forms are used; the derivative
 * recurrences there lose at most a factor ~30 (g2'' at s = 2). */
#define S_SERIES 2.0
#define SA_NSERIES 16

/* (-1)^n/(2n+2)!, (-1)^n/(2n+1)!, (-1)^n/(2n)! */
static const double G1_COEF[SA_NSERIES] = {
    0.5, -0.041666666666666664, 0.001388888888888889, -2.48015873015873e-05,
    2.755731922398589e-07, -2.08767569878681e-09, 1.1470745597729725e-11,
    -4.779477332387385e-14, 1.5619206968586225e-16, -4.110317623312165e-19,
    8.896791392450574e-22, -1.6117375710961184e-24, 2.4795962632247976e-27,
    -3.279889237069838e-30, 3.7699876288159054e-33, -3.8003907548547434e-36,
};
static const double G2_COEF[SA_NSERIES] = {
    1.0, -0.16666666666666666, 0.008333333333333333, -0.0001984126984126984,
    2.7557319223985893e-06, -2.505210838544172e-08, 1.6059043836821613e-10,
    -7.647163731819816e-13, 2.8114572543455206e-15, -8.22063524662433e-18,
    1.9572941063391263e-20, -3.868170170630684e-23, 6.446950284384474e-26,
    -9.183689863795546e-29, 1.1309962886447716e-31, -1.216125041553518e-34,
};
static const double GC_COEF[SA_NSERIES] = {
    1.0, -0.5, 0.041666666666666664, -0.001388888888888889,
    2.48015873015873e-05, -2.755731922398589e-07, 2.08767569878681e-09,
    -1.1470745597729725e-11, 4.779477332387385e-14, -1.5619206968586225e-16,
    4.110317623312165e-19, -8.896791392450574e-22, 1.6117375710961184e-24,
    -2.4795962632247976e-27, 3.279889237069838e-30, -3.7699876288159054e-33,
};

/* Value, first and second derivative of sum_n a[n] s^n (Horner). */
static void series3(const double a[SA_NSERIES], double s, double out[3])
{
    double p = 0.0, d1 = 0.0, d2 = 0.0;
    int i;
    for (i = SA_NSERIES - 1; i >= 0; --i) {
        d2 = d2 * s + d1;
        d1 = d1 * s + p;
        p = p * s + a[i];
    }
    out[0] = p;
    out[1] = d1;
    out[2] = 2.0 * d2;
}

void sa_shape_functions(double s, double g1[3], double g2[3], double gc[3])
{
    if (s < S_SERIES) {
        series3(G1_COEF, s, g1);
        series3(G2_COEF, s, g2);
        series3(GC_COEF, s, gc);
    } else {
        const double th = sqrt(s);
        const double sh = sin(0.5 * th);
        const double c = cos(th);
        g1[0] = 2.0 * sh * sh / s;          /* (1 - cos)/theta^2, no cancellation */
        g2[0] = sin(th) / th;
        gc[0] = c;
        g1[1] = (0.5 * g2[0] - g1[0]) / s;  /* d/ds of (1 - gc)/s */
        g2[1] = (c - g2[0]) / (2.0 * s);
        g1[2] = (0.5 * g2[1] - 2.0 * g1[1]) / s;
        g2[2] = (-0.5 * g2[0] - 3.0 * g2[1]) / (2.0 * s);
        gc[1] = -0.5 * g2[0];
        gc[2] = -0.5 * g2[1];
    }
}

/* ------------------------------------------------------------------------ */
/* Kinematics                                                                */
/* ------------------------------------------------------------------------ */

/* Section properties and the constant map D = d(k_x, k_y, l)/d(f1, f2, f3, p). */
typedef struct {
    double A, EI, EA;
    double D[3][4];
} section;

static void section_of(const sa_params *p, section *sec)
{
    const double r2 = p->r * p->r;
    int i;
    sec->A = SA_PI * r2;
    sec->EI = p->E * (SA_PI * r2 * r2 / 2.0);
    sec->EA = p->E * sec->A;
    for (i = 0; i < 3; ++i) {
        sec->D[0][i] = p->r * TENDON_C[i] / sec->EI;
        sec->D[1][i] = p->r * TENDON_S[i] / sec->EI;
        sec->D[2][i] = -p->l0 / sec->EA;
    }
    sec->D[0][3] = 0.0;
    sec->D[1][3] = 0.0;
    sec->D[2][3] = p->l0 * sec->A / sec->EA;
}

static void curvature_length(const sa_params *p, const section *sec,
                             const double q[SA_NQ], double *kx, double *ky, double *l)
{
    const double f1 = q[SA_F1], f2 = q[SA_F2], f3 = q[SA_F3];
    /* M = sum r_i x (0, 0, -f_i) = (-r sum s_i f_i, r sum c_i f_i, 0) */
    const double My = p->r * (TENDON_C[0] * f1 + TENDON_C[1] * f2 + TENDON_C[2] * f3);
    const double Mx = -p->r * (TENDON_S[0] * f1 + TENDON_S[1] * f2 + TENDON_S[2] * f3);
    const double Ftot = (q[SA_P] - p->p0) * sec->A - (f1 + f2 + f3);
    *kx = My / sec->EI;
    *ky = -Mx / sec->EI + 0.0; /* + 0.0 turns -0 into +0 (phi = 0, not -pi) */
    *l = p->l0 * (1.0 + Ftot / sec->EA);
}

void sa_curvature_length(const sa_params *p, const double q[SA_NQ],
                         double *kx, double *ky, double *l)
{
    section sec;
    section_of(p, &sec);
    curvature_length(p, &sec, q, kx, ky, l);
}

/* Arm-frame point at arc length s of the arc with curvature vector k, and
 * (if tan != NULL) the unit tangent there.  Written once, in hyper-dual
 * arithmetic. */
static void arm_point(sa_hd kx, sa_hd ky, sa_hd s, sa_hd pt[3], sa_hd tan[3])
{
    const sa_hd s2 = hd_mul(s, s);
    const sa_hd th2 = hd_mul(hd_add(hd_mul(kx, kx), hd_mul(ky, ky)), s2);
    double g1[3], g2[3], gc[3];
    sa_hd G1, G2;
    sa_shape_functions(th2.v, g1, g2, gc);
    G1 = hd_apply(th2, g1[0], g1[1], g1[2]);
    G2 = hd_apply(th2, g2[0], g2[1], g2[2]);
    pt[0] = hd_mul(hd_mul(kx, s2), G1);
    pt[1] = hd_mul(hd_mul(ky, s2), G1);
    pt[2] = hd_mul(s, G2);
    if (tan) {
        const sa_hd sG2 = hd_mul(s, G2);
        tan[0] = hd_mul(kx, sG2);
        tan[1] = hd_mul(ky, sG2);
        tan[2] = hd_apply(th2, gc[0], gc[1], gc[2]);
    }
}

/* |(kx, ky)| without hypot (glibc 2.35 versioned hypot anew, and a binary
 * that needs no glibc newer than 2.17 loads on older systems): sqrt of the
 * sum of squares where neither can overflow or underflow (error < 1 ulp,
 * exact when one component is 0), else scaled by the larger component. */
static double kappa_of(double kx, double ky)
{
    double a = fabs(kx), b = fabs(ky), t;
    if (a < b) {
        t = a;
        a = b;
        b = t;
    }
    if (isnan(b))
        return b;
    if (a == 0.0 || b == 0.0 || !isfinite(a))
        return a; /* a NaN or infinite a included */
    if (a < 1e150 && b > 1e-150)
        return sqrt(a * a + b * b);
    t = b / a;
    return a * sqrt(1.0 + t * t);
}

static double phi_of(double kx, double ky)
{
    return (kx == 0.0 && ky == 0.0) ? 0.0 : atan2(ky, kx);
}

/* The backbone needs a base and a tip sample. */
typedef char sa_assert_nbody[(SA_NBODY >= 2) ? 1 : -1];

/* Backbone sample i is at s = l frac(i). */
static double body_fraction(int i) { return (double)i / (double)(SA_NBODY - 1); }

/* Chain rule: rows c of d x / d q from du[c] = d x_c / d(k_x, k_y, l) (or of
 * their directional derivatives) through the constant map D; the base columns
 * are the identity's (with_base) or 0. */
static void chain_rule(const section *sec, double du[3][3], int with_base, double J[3][SA_NQ])
{
    int c, i;
    for (c = 0; c < 3; ++c) {
        J[c][SA_XB] = (with_base && c == 0) ? 1.0 : 0.0;
        J[c][SA_YB] = (with_base && c == 1) ? 1.0 : 0.0;
        for (i = 0; i < 4; ++i)
            J[c][2 + i] = du[c][0] * sec->D[0][i] + du[c][1] * sec->D[1][i] + du[c][2] * sec->D[2][i];
    }
}

/* The direction w = D dq in (k_x, k_y, l) (dq's base part does not bend the arm). */
static void shape_direction(const section *sec, const double dq[SA_NQ], double w[3])
{
    int a;
    for (a = 0; a < 3; ++a)
        w[a] = sec->D[a][0] * dq[SA_F1] + sec->D[a][1] * dq[SA_F2] + sec->D[a][2] * dq[SA_F3]
             + sec->D[a][3] * dq[SA_P];
}

void sa_kinematics(const sa_params *p, const double q[SA_NQ], sa_kin *out)
{
    section sec;
    double kx, ky, l, du[3][3];
    sa_hd pt[3], tan[3], ptl[3];
    int c, i;

    section_of(p, &sec);
    curvature_length(p, &sec, q, &kx, &ky, &l);
    out->kappa = kappa_of(kx, ky);
    out->phi = phi_of(kx, ky);
    out->length = l;

    /* e1 = d/dk_x, e2 = d/dk_y; then e1 = d/dl */
    arm_point(hd_make(kx, 1.0, 0.0, 0.0), hd_make(ky, 0.0, 1.0, 0.0), hd_const(l), pt, tan);
    arm_point(hd_const(kx), hd_const(ky), hd_make(l, 1.0, 0.0, 0.0), ptl, NULL);

    out->x_tip[0] = q[SA_XB] + pt[0].v;
    out->x_tip[1] = q[SA_YB] + pt[1].v;
    out->x_tip[2] = pt[2].v;
    for (c = 0; c < 3; ++c) {
        du[c][0] = pt[c].e1;
        du[c][1] = pt[c].e2;
        du[c][2] = ptl[c].e1;
        out->t_tip[c] = tan[c].v;
    }
    chain_rule(&sec, du, 1, out->J);

    for (i = 0; i < SA_NBODY; ++i) {
        const double s = l * ((double)i / (double)(SA_NBODY - 1));
        sa_hd b[3];
        arm_point(hd_const(kx), hd_const(ky), hd_const(s), b, NULL);
        out->body[i][0] = q[SA_XB] + b[0].v;
        out->body[i][1] = q[SA_YB] + b[1].v;
        out->body[i][2] = b[2].v;
    }
}

void sa_kinematics_dir(const sa_params *p, const double q[SA_NQ],
                       const double dq[SA_NQ], sa_kin *d)
{
    section sec;
    double kx, ky, l, w[3], H[3][3];
    int a, c, i;

    section_of(p, &sec);
    curvature_length(p, &sec, q, &kx, &ky, &l);
    shape_direction(&sec, dq, w);

    {
        const double kappa = kappa_of(kx, ky);
        if (kappa > 0.0) {
            d->kappa = (kx * w[0] + ky * w[1]) / kappa;
            d->phi = (kx * w[1] - ky * w[0]) / (kappa * kappa);
        } else { /* not differentiable at kappa = 0: documented as 0 */
            d->kappa = 0.0;
            d->phi = 0.0;
        }
    }
    d->length = w[2];

    /* e1 = unit direction a in (k_x, k_y, l), e2 = w: the e1e2 part is the
     * derivative of column a of dx/du along w; the e2 part is dx along w. */
    for (a = 0; a < 3; ++a) {
        sa_hd pt[3], tan[3];
        arm_point(hd_make(kx, a == 0 ? 1.0 : 0.0, w[0], 0.0),
                  hd_make(ky, a == 1 ? 1.0 : 0.0, w[1], 0.0),
                  hd_make(l, a == 2 ? 1.0 : 0.0, w[2], 0.0), pt, tan);
        for (c = 0; c < 3; ++c)
            H[c][a] = pt[c].e12;
        if (a == 0) {
            d->x_tip[0] = dq[SA_XB] + pt[0].e2;
            d->x_tip[1] = dq[SA_YB] + pt[1].e2;
            d->x_tip[2] = pt[2].e2;
            for (c = 0; c < 3; ++c)
                d->t_tip[c] = tan[c].e2;
        }
    }
    chain_rule(&sec, H, 0, d->J);

    for (i = 0; i < SA_NBODY; ++i) {
        const double frac = (double)i / (double)(SA_NBODY - 1);
        sa_hd b[3];
        arm_point(hd_make(kx, w[0], 0.0, 0.0), hd_make(ky, w[1], 0.0, 0.0),
                  hd_make(l * frac, w[2] * frac, 0.0, 0.0), b, NULL);
        d->body[i][0] = dq[SA_XB] + b[0].e1;
        d->body[i][1] = dq[SA_YB] + b[1].e1;
        d->body[i][2] = b[2].e1;
    }
}

void sa_body_jacobian(const sa_params *p, const double q[SA_NQ], double J_body[SA_NBODY][3][SA_NQ])
{
    section sec;
    double kx, ky, l, du[3][3];
    int c, i;

    section_of(p, &sec);
    curvature_length(p, &sec, q, &kx, &ky, &l);
    for (i = 0; i < SA_NBODY; ++i) {
        /* the point at s = frac l: e1 = d/dk_x, e2 = d/dk_y; then e1 = d/dl
         * (ds/dl = frac).  frac = 1 is sa_kinematics' J, operation for operation. */
        const double frac = body_fraction(i);
        sa_hd pt[3], ptl[3];
        arm_point(hd_make(kx, 1.0, 0.0, 0.0), hd_make(ky, 0.0, 1.0, 0.0), hd_const(l * frac), pt, NULL);
        arm_point(hd_const(kx), hd_const(ky), hd_make(l * frac, frac, 0.0, 0.0), ptl, NULL);
        for (c = 0; c < 3; ++c) {
            du[c][0] = pt[c].e1;
            du[c][1] = pt[c].e2;
            du[c][2] = ptl[c].e1;
        }
        chain_rule(&sec, du, 1, J_body[i]);
    }
}

void sa_body_jacobian_dir(const sa_params *p, const double q[SA_NQ], const double dq[SA_NQ],
                          double dJ_body[SA_NBODY][3][SA_NQ])
{
    section sec;
    double kx, ky, l, w[3], H[3][3];
    int a, c, i;

    section_of(p, &sec);
    curvature_length(p, &sec, q, &kx, &ky, &l);
    shape_direction(&sec, dq, w);
    for (i = 0; i < SA_NBODY; ++i) {
        /* e1 = unit direction a in (k_x, k_y, l), e2 = w, with s = frac l:
         * the e1e2 part is the derivative of column a of d body_i / du along w */
        const double frac = body_fraction(i);
        for (a = 0; a < 3; ++a) {
            sa_hd pt[3];
            arm_point(hd_make(kx, a == 0 ? 1.0 : 0.0, w[0], 0.0),
                      hd_make(ky, a == 1 ? 1.0 : 0.0, w[1], 0.0),
                      hd_make(l * frac, a == 2 ? frac : 0.0, w[2] * frac, 0.0), pt, NULL);
            for (c = 0; c < 3; ++c)
                H[c][a] = pt[c].e12;
        }
        chain_rule(&sec, H, 0, dJ_body[i]);
    }
}

/* ------------------------------------------------------------------------ */
/* Actuator dynamics                                                         */
/* ------------------------------------------------------------------------ */

static double clamp_setpoint(double u, double lo, double hi, int *clamped)
{
    if (u < lo) {
        *clamped = 1;
        return lo;
    }
    if (u > hi) {
        *clamped = 1;
        return hi;
    }
    *clamped = 0;
    return u;
}

/* der and the flags for one actuator. */
static double actuator_rate(double q, double uc, double tau, double R, int *limited)
{
    const double e = uc - q;
    if (tau > 0.0) {
        const double v = e / tau;
        if (R > 0.0 && fabs(v) > R) {
            *limited = 1;
            return v > 0.0 ? R : -R;
        }
        *limited = 0;
        return v;
    }
    /* ideal actuator (docs/model.md#ideal-actuator: state = clamped set-point, whatever R): it
     * jumps, so it has no finite rate; reported as 0 (CS only, ME rejects
     * tau = 0) */
    (void)R;
    *limited = 0;
    return 0.0;
}

void sa_actuator_derivative(const sa_params *p, const double q[SA_NQ],
                            const double u[SA_NQ], double der[SA_NQ],
                            int saturated[SA_NQ])
{
    int j;
    for (j = 0; j < SA_NQ; ++j) {
        int clamped, limited;
        const double uc = clamp_setpoint(u[j], p->q_min[j], p->q_max[j], &clamped);
        const double v = actuator_rate(q[j], uc, p->tau[j], p->rate_max[j], &limited);
        if (der)
            der[j] = v;
        if (saturated)
            saturated[j] = clamped || limited;
    }
}

double sa_actuator_pattern(const sa_params *p, const double q[SA_NQ], const double u[SA_NQ],
                           double horizon, int saturated[SA_NQ])
{
    double next = HUGE_VAL;
    int j;
    for (j = 0; j < SA_NQ; ++j) {
        int clamped, limited = 0;
        const double uc = clamp_setpoint(u[j], p->q_min[j], p->q_max[j], &clamped);
        const double R = p->rate_max[j], tau = p->tau[j];
        if (tau > 0.0 && R > 0.0) {
            /* time left in the rate-limited ramp: |u_c - q| falls at rate R to R tau */
            const double left = (fabs(uc - q[j]) - R * tau) / R;
            if (left > horizon) {
                limited = 1;
                if (left < next)
                    next = left;
            }
        }
        if (saturated)
            saturated[j] = clamped || limited;
    }
    return next;
}

void sa_actuator_derivative_dir(const sa_params *p, const double q[SA_NQ],
                                const double u[SA_NQ], const double dq[SA_NQ],
                                const double du[SA_NQ], double dder[SA_NQ])
{
    int j;
    for (j = 0; j < SA_NQ; ++j) {
        int clamped, limited;
        const double uc = clamp_setpoint(u[j], p->q_min[j], p->q_max[j], &clamped);
        (void)actuator_rate(q[j], uc, p->tau[j], p->rate_max[j], &limited);
        if (limited || !(p->tau[j] > 0.0)) {
            dder[j] = 0.0;
        } else {
            dder[j] = (clamped ? 0.0 : du[j]) / p->tau[j] - dq[j] / p->tau[j];
        }
    }
}

void sa_point_dir(const sa_params *p, const double q[SA_NQ], const double u[SA_NQ],
                  const double dq[SA_NQ], const double du[SA_NQ], sa_point *d)
{
    memcpy(d->q, dq, sizeof d->q);
    sa_actuator_derivative_dir(p, q, u, dq, du, d->der);
    sa_kinematics_dir(p, q, dq, &d->kin);
    sa_body_jacobian_dir(p, q, dq, d->J_body);
}

void sa_state_nominals(const sa_params *p, double x[SA_NQ])
{
    int j;
    for (j = 0; j < SA_NQ; ++j) {
        const double a = fabs(p->q_min[j]), b = fabs(p->q_max[j]);
        const double m = a > b ? a : b;
        x[j] = (isfinite(m) && m > 0.0) ? m : 1.0;
    }
}

/* Closed-form solution over h of one actuator. */
static double actuator_advance(double q0, double uc, double tau, double R, double h,
                               int *limited)
{
    const double e0 = uc - q0;
    const double ae = fabs(e0);
    *limited = 0;
    if (e0 == 0.0 || h <= 0.0)
        return q0;
    if (!(tau > 0.0))
        return uc; /* ideal: state = clamped set-point (the rate limit does not apply) */
    if (R > 0.0 && ae > R * tau) {
        /* linear phase until |u_c - q| = R tau, at t1 */
        const double t1 = (ae - R * tau) / R;
        double q1;
        *limited = 1;
        if (h <= t1)
            return q0 + (e0 > 0.0 ? R * h : -R * h);
        q1 = uc - (e0 > 0.0 ? R * tau : -R * tau);
        return q1 + (uc - q1) * -expm1(-(h - t1) / tau);
    }
    return q0 + e0 * -expm1(-h / tau);
}

void sa_actuator_step(const sa_params *p, const double q0[SA_NQ],
                      const double u[SA_NQ], double h, double q1[SA_NQ],
                      int saturated[SA_NQ])
{
    int j;
    for (j = 0; j < SA_NQ; ++j) {
        int clamped, limited;
        const double uc = clamp_setpoint(u[j], p->q_min[j], p->q_max[j], &clamped);
        const double qn = actuator_advance(q0[j], uc, p->tau[j], p->rate_max[j], h, &limited);
        if (saturated)
            saturated[j] = clamped || limited;
        q1[j] = qn;
    }
}

/* ------------------------------------------------------------------------ */
/* Validation                                                                */
/* ------------------------------------------------------------------------ */

enum { RULE_NONE, RULE_POSITIVE, RULE_NONNEG, RULE_FINITE };

static const struct {
    const char *name;
    int rule;
} RULES[] = {
    {"r", RULE_POSITIVE},      {"E", RULE_POSITIVE},     {"l0", RULE_POSITIVE},
    {"p0", RULE_FINITE},       {"tau", RULE_NONNEG},     {"rate_max", RULE_NONNEG},
    {"q_min", RULE_FINITE},    {"q_max", RULE_FINITE},   {"q_cmd", RULE_FINITE},
    {"q", RULE_FINITE},
};

/* Physical bounds (SI units), beyond the rules above.  They are far outside
 * any arm this model describes, and inside them the kinematics stays finite
 * in double precision (no square of a length, force or modulus overflows,
 * r^4 does not underflow).  What still overflows at the corners (e.g. a
 * tiny tau with a large range in Model Exchange) is refused where it is
 * evaluated: the glue checks every calculated value (fmu_instance.c). */
static const struct {
    const char *name;
    double lo, hi;
    const char *what;
} BOUNDS[] = {
    {"r", SA_R_MIN, SA_R_MAX, "m (cross-section radius: a continuum beam from a nanometre to a kilometre)"},
    {"E", SA_E_MIN, SA_E_MAX, "Pa (Young's modulus: from the softest gels to beyond diamond)"},
    {"l0", SA_L0_MIN, SA_L0_MAX, "m (relaxed length: from a nanometre to a kilometre)"},
    {"p0", -SA_P_MAX, SA_P_MAX, "Pa (pressure: beyond any pneumatic actuator)"},
};

/* Bound of |q_j|, |q_min_j|, |q_max_j| per actuator coordinate. */
static const double Q_BOUND[SA_NQ] = {SA_XY_MAX, SA_XY_MAX, SA_F_MAX, SA_F_MAX, SA_F_MAX, SA_P_MAX};
static const char *const Q_BOUND_WHAT[SA_NQ] = {
    "m (base position: within a thousand kilometres)", "m (base position: within a thousand kilometres)",
    "N (tendon force: within a giganewton)", "N (tendon force: within a giganewton)",
    "N (tendon force: within a giganewton)", "Pa (pressure: beyond any pneumatic actuator)",
};

/* The physical bound of element index1 of name: 1 and lo, hi, what if it
 * has one. */
static int bound_of(const char *name, size_t index1, double *lo, double *hi, const char **what)
{
    size_t i;
    for (i = 0; i < sizeof BOUNDS / sizeof BOUNDS[0]; ++i) {
        if (strcmp(BOUNDS[i].name, name) == 0) {
            *lo = BOUNDS[i].lo;
            *hi = BOUNDS[i].hi;
            *what = BOUNDS[i].what;
            return 1;
        }
    }
    if ((strcmp(name, "q") == 0 || strcmp(name, "q_min") == 0 || strcmp(name, "q_max") == 0)
        && index1 >= 1 && index1 <= SA_NQ) {
        *hi = Q_BOUND[index1 - 1];
        *lo = -*hi;
        *what = Q_BOUND_WHAT[index1 - 1];
        return 1;
    }
    return 0;
}

int sa_check_value(const char *name, size_t index1, double v, char *msg, size_t n)
{
    size_t i;
    int rule = RULE_NONE;
    char el[64], val[40], a[40], b[40];
    const char *what = NULL, *unit = NULL;
    double lo, hi;

    if (!name)
        return 0;
    for (i = 0; i < sizeof RULES / sizeof RULES[0]; ++i) {
        if (strcmp(RULES[i].name, name) == 0) {
            rule = RULES[i].rule;
            break;
        }
    }
    switch (rule) {
    case RULE_POSITIVE:
        if (!isfinite(v) || !(v > 0.0))
            what = isfinite(v) ? "must be > 0" : "must be finite and > 0";
        break;
    case RULE_NONNEG:
        if (!isfinite(v) || !(v >= 0.0))
            what = isfinite(v) ? "must be >= 0" : "must be finite and >= 0";
        break;
    case RULE_FINITE:
        if (!isfinite(v))
            what = "must be finite";
        break;
    default:
        break;
    }
    if (!what && bound_of(name, index1, &lo, &hi, &unit) && !(v >= lo && v <= hi))
        what = "is outside its physical range";
    if (!what)
        return 0;
    if (msg && n > 0) {
        sa_element_name(name, 0, 0, index1, el, sizeof el);
        sa_format_double(v, val, sizeof val);
        if (unit) {
            sa_format_double(lo, a, sizeof a);
            sa_format_double(hi, b, sizeof b);
            snprintf(msg, n, "%s = %s %s: expected a value in [%s, %s] %s", el, val, what, a, b, unit);
        } else {
            snprintf(msg, n, "%s = %s %s", el, val, what);
        }
    }
    return 1;
}

int sa_check_param_values(const sa_params *p, char *msg, size_t n)
{
    size_t j;
    if (sa_check_value("r", 0, p->r, msg, n) || sa_check_value("E", 0, p->E, msg, n)
        || sa_check_value("p0", 0, p->p0, msg, n) || sa_check_value("l0", 0, p->l0, msg, n))
        return 1;
    for (j = 0; j < SA_NQ; ++j) {
        if (sa_check_value("tau", j + 1, p->tau[j], msg, n)
            || sa_check_value("rate_max", j + 1, p->rate_max[j], msg, n)
            || sa_check_value("q_min", j + 1, p->q_min[j], msg, n)
            || sa_check_value("q_max", j + 1, p->q_max[j], msg, n))
            return 1;
    }
    return 0;
}

int sa_check_params(const sa_params *p, char *msg, size_t n)
{
    size_t j;
    char a[40], b[40];
    if (sa_check_param_values(p, msg, n))
        return 1;
    for (j = 0; j < SA_NQ; ++j) {
        if (p->q_min[j] > p->q_max[j]) {
            if (msg && n > 0) {
                sa_format_double(p->q_min[j], a, sizeof a);
                sa_format_double(p->q_max[j], b, sizeof b);
                snprintf(msg, n, "q_min[%u] = %s > q_max[%u] = %s: must be q_min <= q_max",
                         (unsigned)(j + 1), a, (unsigned)(j + 1), b);
            }
            return 1;
        }
    }
    return 0;
}

int sa_check_start(const sa_params *p, const double q[SA_NQ], char *msg, size_t n)
{
    size_t j;
    char v[40], a[40], b[40];
    for (j = 0; j < SA_NQ; ++j) {
        if (sa_check_value("q", j + 1, q[j], msg, n))
            return 1;
        if (q[j] < p->q_min[j] || q[j] > p->q_max[j]) {
            if (msg && n > 0) {
                sa_format_double(q[j], v, sizeof v);
                sa_format_double(p->q_min[j], a, sizeof a);
                sa_format_double(p->q_max[j], b, sizeof b);
                snprintf(msg, n, "q[%u] = %s (start value) must be inside [q_min[%u], q_max[%u]] = [%s, %s]",
                         (unsigned)(j + 1), v, (unsigned)(j + 1), (unsigned)(j + 1), a, b);
            }
            return 1;
        }
    }
    return 0;
}

int sa_check_model_exchange(const sa_params *p, char *msg, size_t n)
{
    size_t j;
    for (j = 0; j < SA_NQ; ++j) {
        if (!(p->tau[j] > 0.0)) {
            if (msg && n > 0)
                snprintf(msg, n,
                         "tau[%u] = 0 is not supported in Model Exchange: an ideal actuator has no "
                         "continuous state (use tau[%u] > 0, or Co-Simulation, which supports tau = 0)",
                         (unsigned)(j + 1), (unsigned)(j + 1));
            return 1;
        }
    }
    return 0;
}
