/*
 * nav.c - the navigation controller (docs/model.md, "Navigation" to "Control
 * step"), transcribed from softarm_fmu/controller/{navigation, geometry,
 * avoidance, redundancy, sensor, core}.py.
 *
 * Every expression keeps the Python operand order and parenthesisation
 * (Python and C both evaluate a*b*c as (a*b)*c, sums left to right), the same
 * libm functions are called (sqrt, atan2, exp, asin, copysign, hypot), and
 * the Python branches on min/max ties are reproduced, so the results are
 * bit-identical to the Python controller under IEEE-754 double arithmetic
 * without contraction (C99 mode: GCC does not fuse a*b+c into an FMA there).
 */
#include <math.h>
#include <string.h>

#include "body.h"
#include "nav.h"

typedef double vec3[3];

/* math.pi */
#define NAV_PI 3.141592653589793

/* navigation.ZERO_SPEED, geometry.ANTIPODAL_EPS / SMALL_ANGLE / NEAR_PI_SIN */
#define ZERO_SPEED 1e-12
#define ANTIPODAL_EPS 1e-8
#define SMALL_ANGLE 1e-4
#define NEAR_PI_SIN 1e-4
/* avoidance.LO_MIN / RHO_MIN / EFP_CAP */
#define LO_MIN 0.05
#define RHO_MIN 1e-4
#define EFP_CAP 4.0
/* redundancy.TARGET_MARGIN / EPS_M / BASE_FREEZE */
#define TARGET_MARGIN 0.05
#define EPS_M 1e-4
#define BASE_FREEZE 0.01
/* core.REACHED_SPEED_FRACTION / WINDUP_MARGIN */
#define REACHED_SPEED_FRACTION 0.2
#define WINDUP_MARGIN 0.1
/* core.DISTAL / GOAL_CLEAR_M / GOAL_CLEAR_RAMP_M (body mode) */
#define DISTAL 0.5
#define GOAL_CLEAR_M 0.003
#define GOAL_CLEAR_RAMP_M 0.005

/* ---------------------------------------------------------------- geometry */

static double norm3(const double a[3]) { return sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]); }

static void cross3(const double a[3], const double b[3], double out[3])
{
    double x = a[1] * b[2] - a[2] * b[1];
    double y = a[2] * b[0] - a[0] * b[2];
    double z = a[0] * b[1] - a[1] * b[0];
    out[0] = x;
    out[1] = y;
    out[2] = z;
}

/* geometry.antipodal_axis */
static void antipodal_axis(const double r_ref[3], double a[3])
{
    static const double ez[3] = {0.0, 0.0, 1.0}, ex[3] = {1.0, 0.0, 0.0};
    double n;
    cross3(r_ref, ez, a);
    if (norm3(a) < 0.1)
        cross3(r_ref, ex, a);
    n = norm3(a);
    a[0] = a[0] / n;
    a[1] = a[1] / n;
    a[2] = a[2] / n;
}

/* geometry.rotation_onto: R r_ref = d/|d| */
static void rotation_onto(const double r_ref[3], const double d_in[3], double R[3][3])
{
    double n = norm3(d_in);
    double d[3], s0, s1, s2, one_plus_c, w[3], k, ww;
    d[0] = d_in[0] / n;
    d[1] = d_in[1] / n;
    d[2] = d_in[2] / n;
    s0 = r_ref[0] + d[0];
    s1 = r_ref[1] + d[1];
    s2 = r_ref[2] + d[2];
    one_plus_c = 0.5 * (s0 * s0 + s1 * s1 + s2 * s2);
    if (sqrt(2.0 * one_plus_c) < ANTIPODAL_EPS) {
        double a[3];
        int i, j;
        antipodal_axis(r_ref, a);
        for (i = 0; i < 3; ++i)
            for (j = 0; j < 3; ++j)
                R[i][j] = i == j ? 2 * a[i] * a[j] - 1.0 : 2 * a[i] * a[j];
        return;
    }
    cross3(r_ref, d, w);
    k = 1.0 / one_plus_c;
    ww = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    R[0][0] = 1.0 + k * (w[0] * w[0] - ww);
    R[0][1] = -w[2] + k * w[0] * w[1];
    R[0][2] = w[1] + k * w[0] * w[2];
    R[1][0] = w[2] + k * w[1] * w[0];
    R[1][1] = 1.0 + k * (w[1] * w[1] - ww);
    R[1][2] = -w[0] + k * w[1] * w[2];
    R[2][0] = -w[1] + k * w[2] * w[0];
    R[2][1] = w[0] + k * w[2] * w[1];
    R[2][2] = 1.0 + k * (w[2] * w[2] - ww);
}

/* geometry.log_so3 */
static void log_so3(const double R[3][3], double out[3])
{
    double vx = 0.5 * (R[2][1] - R[1][2]);
    double vy = 0.5 * (R[0][2] - R[2][0]);
    double vz = 0.5 * (R[1][0] - R[0][1]);
    double s = sqrt(vx * vx + vy * vy + vz * vz);
    double c = 0.5 * (R[0][0] + R[1][1] + R[2][2] - 1.0);
    double beta = atan2(s, c), f;
    if (beta < SMALL_ANGLE) {
        f = 1.0 + beta * beta / 6.0;
        out[0] = f * vx;
        out[1] = f * vy;
        out[2] = f * vz;
        return;
    }
    if (c < 0.0 && s < NEAR_PI_SIN) {
        double one_minus_c = 1.0 - c, diag[3], col[3], a[3], ai, n;
        int i, j;
        for (j = 0; j < 3; ++j)
            diag[j] = (R[j][j] - c) / one_minus_c;
        i = 0; /* max(range(3), key=diag): the first maximal */
        for (j = 1; j < 3; ++j)
            if (diag[j] > diag[i])
                i = j;
        for (j = 0; j < 3; ++j)
            col[j] = 0.5 * (R[j][i] + R[i][j]) / one_minus_c;
        col[i] = diag[i];
        ai = sqrt(0.0 > diag[i] ? 0.0 : diag[i]); /* max(diag[i], 0.0) */
        for (j = 0; j < 3; ++j)
            a[j] = col[j] / ai;
        n = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]);
        for (j = 0; j < 3; ++j)
            a[j] = a[j] / n;
        if (a[0] * vx + a[1] * vy + a[2] * vz < 0.0)
            for (j = 0; j < 3; ++j)
                a[j] = -a[j];
        out[0] = beta * a[0];
        out[1] = beta * a[1];
        out[2] = beta * a[2];
        return;
    }
    f = beta / s;
    out[0] = f * vx;
    out[1] = f * vy;
    out[2] = f * vz;
}

/* ---------------------------------------------------------------- navigation */

/* navigation.geometric_force */
static void geometric_force(const double r_g[3], const double xd[3], double K_omega,
                            const double r_ref[3], double F[3])
{
    double Rv[3][3], Rg[3][3], Re[3][3], we[3], wg[3], wref[3];
    int i, j;
    F[0] = F[1] = F[2] = 0.0;
    if (sqrt(xd[0] * xd[0] + xd[1] * xd[1] + xd[2] * xd[2]) < ZERO_SPEED)
        return;
    if (r_g[0] == 0.0 && r_g[1] == 0.0 && r_g[2] == 0.0)
        return;
    rotation_onto(r_ref, xd, Rv);
    rotation_onto(r_ref, r_g, Rg);
    /* matmul(transpose(R_g), R_v) */
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 3; ++j)
            Re[i][j] = Rg[0][i] * Rv[0][j] + Rg[1][i] * Rv[1][j] + Rg[2][i] * Rv[2][j];
    log_so3(Re, we);
    for (i = 0; i < 3; ++i)
        wg[i] = -K_omega * we[i];
    for (i = 0; i < 3; ++i)
        wref[i] = Rg[i][0] * wg[0] + Rg[i][1] * wg[1] + Rg[i][2] * wg[2];
    cross3(wref, xd, F);
}

/* navigation.speed_force */
static void speed_force(const double r_g[3], const double xd[3], double K_v, double v_d, double F[3])
{
    double v = sqrt(xd[0] * xd[0] + xd[1] * xd[1] + xd[2] * xd[2]), k;
    if (v < ZERO_SPEED) {
        double g = sqrt(r_g[0] * r_g[0] + r_g[1] * r_g[1] + r_g[2] * r_g[2]);
        if (g == 0.0) {
            F[0] = F[1] = F[2] = 0.0;
            return;
        }
        k = K_v * v_d / g;
        F[0] = k * r_g[0];
        F[1] = k * r_g[1];
        F[2] = k * r_g[2];
        return;
    }
    k = -K_v * (v - v_d) / v;
    F[0] = k * xd[0];
    F[1] = k * xd[1];
    F[2] = k * xd[2];
}

/* navigation.go_to_goal_force */
static void go_to_goal_force(const nav_config *cfg, const double r_g[3], const double xd[3], double F[3])
{
    double g = sqrt(r_g[0] * r_g[0] + r_g[1] * r_g[1] + r_g[2] * r_g[2]);
    double a[3], b[3];
    int i;
    if (g < cfg->r_gl) {
        for (i = 0; i < 3; ++i)
            F[i] = cfg->K_P * r_g[i] - cfg->K_D * xd[i];
        return;
    }
    geometric_force(r_g, xd, cfg->K_omega, cfg->r_ref, a);
    speed_force(r_g, xd, cfg->K_v, cfg->v_d, b);
    for (i = 0; i < 3; ++i)
        F[i] = a[i] + b[i];
}

/* ---------------------------------------------------------------- avoidance */

/* avoidance.clearance (radius already checked to lie in [0, r_l)) */
static double clearance(double rho, double radius, double r_l)
{
    double d = radius != 0.0 ? (rho - radius) * (r_l / (r_l - radius)) : rho;
    return d > RHO_MIN ? d : RHO_MIN;
}

/* avoidance._unit: 0 for the zero vector */
static int unit3(double x, double y, double z, double out[3])
{
    double n = sqrt(x * x + y * y + z * z);
    if (n == 0.0)
        return 0;
    out[0] = x / n;
    out[1] = y / n;
    out[2] = z / n;
    return 1;
}

/* avoidance.fixed_perpendicular */
static void fixed_perpendicular(const double n[3], double out[3])
{
    double x = -n[1], y = n[0];
    if (x * x + y * y >= 0.01) {
        unit3(x, y, 0.0, out);
        return;
    }
    unit3(n[2], 0.0, -n[0], out);
}

/* avoidance._blend */
static void blend(const double a[3], const double fb[3], double floor_, double out[3])
{
    double na = sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]), w;
    if (na >= floor_) {
        out[0] = a[0] / na;
        out[1] = a[1] / na;
        out[2] = a[2] / na;
        return;
    }
    w = floor_ - na;
    if (!unit3(a[0] + w * fb[0], a[1] + w * fb[1], a[2] + w * fb[2], out)) {
        out[0] = fb[0];
        out[1] = fb[1];
        out[2] = fb[2];
    }
}

/* avoidance.magnetic_current */
static void magnetic_current(const double l_a[3], const double r_o[3], const double r_g[3], double lo[3])
{
    double rr = r_o[0] * r_o[0] + r_o[1] * r_o[1] + r_o[2] * r_o[2];
    double k = (l_a[0] * r_o[0] + l_a[1] * r_o[1] + l_a[2] * r_o[2]) / rr;
    double nlo, rho, n[3], p[3], g[3], t[3], d[3];
    lo[0] = l_a[0] - k * r_o[0];
    lo[1] = l_a[1] - k * r_o[1];
    lo[2] = l_a[2] - k * r_o[2];
    nlo = sqrt(lo[0] * lo[0] + lo[1] * lo[1] + lo[2] * lo[2]);
    if (nlo >= LO_MIN || k <= 0.0)
        return;
    rho = sqrt(rr);
    n[0] = r_o[0] / rho;
    n[1] = r_o[1] / rho;
    n[2] = r_o[2] / rho;
    fixed_perpendicular(n, p);
    if (!unit3(r_g[0], r_g[1], r_g[2], g)) {
        t[0] = p[0];
        t[1] = p[1];
        t[2] = p[2];
    } else {
        double gn = g[0] * n[0] + g[1] * n[1] + g[2] * n[2], a[3];
        a[0] = g[0] - gn * n[0];
        a[1] = g[1] - gn * n[1];
        a[2] = g[2] - gn * n[2];
        blend(a, p, LO_MIN, t);
    }
    blend(lo, t, LO_MIN, d);
    lo[0] = LO_MIN * d[0];
    lo[1] = LO_MIN * d[1];
    lo[2] = LO_MIN * d[2];
}

/* avoidance.mfi_turn (approach_only = True), in place on xd */
static void mfi_turn(const double r_o[3], double xd[3], const double r_g[3], double c, double r_l,
                     double dt, double radius)
{
    double rho = sqrt(r_o[0] * r_o[0] + r_o[1] * r_o[1] + r_o[2] * r_o[2]);
    double v = sqrt(xd[0] * xd[0] + xd[1] * xd[1] + xd[2] * xd[2]);
    double l_a[3], n[3], lo[3], m, t[3], s, cd, sd, k, a, b;
    if (rho >= r_l || rho == 0.0 || v == 0.0)
        return;
    if (xd[0] * r_o[0] + xd[1] * r_o[1] + xd[2] * r_o[2] <= 0.0)
        return;
    l_a[0] = xd[0] / v;
    l_a[1] = xd[1] / v;
    l_a[2] = xd[2] / v;
    n[0] = r_o[0] / rho;
    n[1] = r_o[1] / rho;
    n[2] = r_o[2] / rho;
    magnetic_current(l_a, r_o, r_g, lo);
    m = sqrt(lo[0] * lo[0] + lo[1] * lo[1] + lo[2] * lo[2]);
    if (m == 0.0)
        return;
    t[0] = lo[0] / m;
    t[1] = lo[1] / m;
    t[2] = lo[2] / m;
    s = l_a[0] * n[0] + l_a[1] * n[1] + l_a[2] * n[2];
    cd = 1.0 < m ? 1.0 : m; /* min(m, 1.0) */
    {
        double e = 1.0 - cd * cd;
        sd = copysign(sqrt(e > 0.0 ? e : 0.0), s); /* max(0.0, e) */
    }
    sd *= exp(-c * dt / clearance(rho, radius, r_l));
    k = v / sqrt(cd * cd + sd * sd);
    a = k * cd;
    b = k * sd;
    xd[0] = a * t[0] + b * n[0];
    xd[1] = a * t[1] + b * n[1];
    xd[2] = a * t[2] + b * n[2];
}

/* avoidance.efp_force (with the cap) */
static void efp_force(const double r_o[3], double c_e, double r_l, double max_norm, double radius,
                      double F[3])
{
    double rho = sqrt(r_o[0] * r_o[0] + r_o[1] * r_o[1] + r_o[2] * r_o[2]), d, k;
    F[0] = F[1] = F[2] = 0.0;
    if (rho >= r_l || rho == 0.0)
        return;
    d = clearance(rho, radius, r_l);
    k = -c_e * (1.0 / d - 1.0 / r_l) / (d * d * rho);
    if (-k * rho > max_norm)
        k = -max_norm / rho;
    F[0] = k * r_o[0];
    F[1] = k * r_o[1];
    F[2] = k * r_o[2];
}

/* ---------------------------------------------------------------- sensor */

/* Obstacle.closest_point_xyz; returns inside */
int nav_closest_point(const nav_obstacle *o, double x, double y, double z, double p[3])
{
    if (o->kind == NAV_KIND_SPHERE) {
        double dx = x - o->c[0], dy = y - o->c[1], dz = z - o->c[2];
        double n = sqrt(dx * dx + dy * dy + dz * dz), k;
        if (n == 0.0) {
            p[0] = o->c[0] + o->radius;
            p[1] = o->c[1];
            p[2] = o->c[2];
            return 1;
        }
        k = o->radius / n;
        p[0] = o->c[0] + k * dx;
        p[1] = o->c[1] + k * dy;
        p[2] = o->c[2] + k * dz;
        return n < o->radius;
    }
    if (o->kind == NAV_KIND_RECTANGLE) {
        double dx = x - o->c[0], dy = y - o->c[1], dz = z - o->c[2];
        double ha = o->h[0], hb = o->h[1];
        double a = dx * o->u[0] + dy * o->u[1] + dz * o->u[2];
        double b = dx * o->v[0] + dy * o->v[1] + dz * o->v[2];
        a = a > ha ? ha : (a < -ha ? -ha : a);
        b = b > hb ? hb : (b < -hb ? -hb : b);
        p[0] = o->c[0] + a * o->u[0] + b * o->v[0];
        p[1] = o->c[1] + a * o->u[1] + b * o->v[1];
        p[2] = o->c[2] + a * o->u[2] + b * o->v[2];
        return 0;
    }
    {   /* box */
        double d[3];
        int i, inside;
        d[0] = x - o->c[0];
        d[1] = y - o->c[1];
        d[2] = z - o->c[2];
        inside = fabs(d[0]) < o->h[0] && fabs(d[1]) < o->h[1] && fabs(d[2]) < o->h[2];
        if (inside) {
            int k = 0; /* min(range(3), key=h[i] - |d[i]|): the first minimal */
            for (i = 1; i < 3; ++i)
                if (o->h[i] - fabs(d[i]) < o->h[k] - fabs(d[k]))
                    k = i;
            d[k] = d[k] >= 0 ? o->h[k] : -o->h[k];
        } else {
            for (i = 0; i < 3; ++i) {
                if (d[i] > o->h[i])
                    d[i] = o->h[i];
                else if (d[i] < -o->h[i])
                    d[i] = -o->h[i];
            }
        }
        p[0] = o->c[0] + d[0];
        p[1] = o->c[1] + d[1];
        p[2] = o->c[2] + d[2];
        return inside;
    }
}

/* sensor.Sensor.sense_xyz; returns 1 and r_o when something is in range */
static int sense(const nav_config *cfg, double x, double y, double z, double r_o[3])
{
    double best = cfg->r_l;
    int found = 0, i;
    for (i = 0; i < cfg->n_obstacles; ++i) {
        const nav_obstacle *o = &cfg->obs[i];
        double dx = o->c[0] - x, dy = o->c[1] - y, dz = o->c[2] - z, p[3], rx, ry, rz, dist;
        int inside;
        if (dx * dx + dy * dy + dz * dz >= o->reach * o->reach)
            continue;
        inside = nav_closest_point(o, x, y, z, p);
        rx = p[0] - x;
        ry = p[1] - y;
        rz = p[2] - z;
        dist = sqrt(rx * rx + ry * ry + rz * rz);
        if (inside) {
            rx = -rx;
            ry = -ry;
            rz = -rz;
            dist = -dist;
        }
        if (dist < best) {
            best = dist;
            r_o[0] = rx;
            r_o[1] = ry;
            r_o[2] = rz;
            found = 1;
        }
    }
    return found;
}

/* ---------------------------------------------------------------- redundancy */

/* redundancy.resolve */
static void resolve(const double J[18], const double s2[6], const double xd[3], const double z[6],
                    double lam, double qdot[6])
{
    const double *J0 = J, *J1 = J + 6, *J2 = J + 12;
    double w0 = xd[0] - lam * (J0[0] * z[0] + J0[1] * z[1] + J0[2] * z[2] + J0[3] * z[3] + J0[4] * z[4] + J0[5] * z[5]);
    double w1 = xd[1] - lam * (J1[0] * z[0] + J1[1] * z[1] + J1[2] * z[2] + J1[3] * z[3] + J1[4] * z[4] + J1[5] * z[5]);
    double w2 = xd[2] - lam * (J2[0] * z[0] + J2[1] * z[1] + J2[2] * z[2] + J2[3] * z[3] + J2[4] * z[4] + J2[5] * z[5]);
    double B0[6], B1[6], B2[6];
    double m00 = 0.0, m01 = 0.0, m02 = 0.0, m11 = 0.0, m12 = 0.0, m22 = 0.0;
    double c00, c01, c02, c11, c12, c22, det, tr, sigma, inv, y0, y1, y2;
    int j;
    for (j = 0; j < 6; ++j) {
        B0[j] = J0[j] * s2[j];
        B1[j] = J1[j] * s2[j];
        B2[j] = J2[j] * s2[j];
    }
    /* sum(...) starts from the integer 0: 0 + x == x exactly, as 0.0 + x here */
    for (j = 0; j < 6; ++j)
        m00 += B0[j] * J0[j];
    for (j = 0; j < 6; ++j)
        m01 += B0[j] * J1[j];
    for (j = 0; j < 6; ++j)
        m02 += B0[j] * J2[j];
    for (j = 0; j < 6; ++j)
        m11 += B1[j] * J1[j];
    for (j = 0; j < 6; ++j)
        m12 += B1[j] * J2[j];
    for (j = 0; j < 6; ++j)
        m22 += B2[j] * J2[j];
    c00 = m11 * m22 - m12 * m12;
    c01 = m02 * m12 - m01 * m22;
    c02 = m01 * m12 - m02 * m11;
    det = m00 * c00 + m01 * c01 + m02 * c02;
    tr = m00 + m11 + m22;
    sigma = tr > 0.0 ? det / (0.25 * tr * tr) : 0.0;
    if (sigma < EPS_M) {
        double mu2 = EPS_M - sigma;
        m00 += mu2;
        m11 += mu2;
        m22 += mu2;
        c00 = m11 * m22 - m12 * m12;
        c01 = m02 * m12 - m01 * m22;
        c02 = m01 * m12 - m02 * m11;
        det = m00 * c00 + m01 * c01 + m02 * c02;
    }
    c11 = m00 * m22 - m02 * m02;
    c12 = m01 * m02 - m00 * m12;
    c22 = m00 * m11 - m01 * m01;
    inv = 1.0 / det;
    y0 = (c00 * w0 + c01 * w1 + c02 * w2) * inv;
    y1 = (c01 * w0 + c11 * w1 + c12 * w2) * inv;
    y2 = (c02 * w0 + c12 * w1 + c22 * w2) * inv;
    for (j = 0; j < 6; ++j)
        qdot[j] = lam * z[j] + B0[j] * y0 + B1[j] * y1 + B2[j] * y2;
}

/* redundancy.targets (with base_target, target_length, tendon_target, target_pressure) */
static void targets(const nav_config *cfg, nav_state *s, const double q[6], const double x_g[3],
                    double kappa, double p_cmd, double out[6])
{
    double dx = q[0] - x_g[0], dy = q[1] - x_g[1];
    double n = sqrt(dx * dx + dy * dy);
    double freeze = BASE_FREEZE > 1e-12 ? BASE_FREEZE : 1e-12;
    double xb, yb, rx, ry, rz, chord, x, l_T, f_T, A, p_T;
    int j;
    if (n > freeze) {
        s->base_dir[0] = dx / n;
        s->base_dir[1] = dy / n;
    }
    xb = x_g[0] + cfg->l0 * s->base_dir[0];
    yb = x_g[1] + cfg->l0 * s->base_dir[1];
    rx = x_g[0] - xb;
    ry = x_g[1] - yb;
    rz = x_g[2];
    chord = sqrt(rx * rx + ry * ry + rz * rz);
    x = fabs(kappa) * chord;
    if (x < 1e-4) {
        l_T = chord * (1.0 + x * x / 24.0);
    } else {
        double h = 0.5 * x;
        l_T = 2.0 / fabs(kappa) * asin(1.0 < h ? 1.0 : h);
    }
    /* tendon_target(f_min, f_max, r, lo[5], hi[5], p_cmd) */
    f_T = 0.5 * (cfg->f_min + cfg->f_max);
    A = NAV_PI * cfg->r * cfg->r;
    if (p_cmd < cfg->t_lo[5])
        f_T = f_T + A * (cfg->t_lo[5] - p_cmd) / 3.0;
    else if (p_cmd > cfg->t_hi[5])
        f_T = f_T - A * (p_cmd - cfg->t_hi[5]) / 3.0;
    /* target_pressure(q2 + q3 + q4, l_T, ...) */
    p_T = cfg->p0 + (q[2] + q[3] + q[4]) / A + (l_T - cfg->l0) / cfg->l0 * cfg->E;
    out[0] = xb;
    out[1] = yb;
    out[2] = out[3] = out[4] = f_T;
    out[5] = p_T;
    for (j = 0; j < 6; ++j) {
        if (out[j] < cfg->t_lo[j])
            out[j] = cfg->t_lo[j];
        else if (out[j] > cfg->t_hi[j])
            out[j] = cfg->t_hi[j];
    }
}

/* ---------------------------------------------------------------- controller */

void nav_prepare(nav_config *cfg)
{
    double n = sqrt(cfg->r_ref[0] * cfg->r_ref[0] + cfg->r_ref[1] * cfg->r_ref[1] + cfg->r_ref[2] * cfg->r_ref[2]);
    int j;
    for (j = 0; j < 3; ++j)
        cfg->r_ref[j] = cfg->r_ref[j] / n;
    for (j = 0; j < 6; ++j) {
        double a = cfg->q_min[j], b = cfg->q_max[j], span = b - a;
        cfg->s2[j] = span * span;
        cfg->t_lo[j] = a + TARGET_MARGIN * (b - a);
        cfg->t_hi[j] = b - TARGET_MARGIN * (b - a);
        cfg->c_lo[j] = a - WINDUP_MARGIN * span;
        cfg->c_hi[j] = b + WINDUP_MARGIN * span;
    }
    cfg->v_reached = REACHED_SPEED_FRACTION * cfg->v_d;
    cfg->efp_cap = EFP_CAP * cfg->K_v * cfg->v_d;
    for (j = 0; j < cfg->n_obstacles; ++j) {
        nav_obstacle *o = &cfg->obs[j];
        double br;
        if (o->kind == NAV_KIND_SPHERE)
            br = o->radius;
        else if (o->kind == NAV_KIND_RECTANGLE)
            br = 0.5 * hypot(2.0 * o->h[0], 2.0 * o->h[1]);
        else
            br = sqrt(o->h[0] * o->h[0] + o->h[1] * o->h[1] + o->h[2] * o->h[2]);
        o->reach = br + cfg->r_l;
    }
}

void nav_reset(const nav_config *cfg, nav_state *s)
{
    int j;
    memset(s, 0, sizeof *s);
    for (j = 0; j < 6; ++j) {
        s->q_cmd[j] = cfg->q0[j];
        s->q_T[j] = cfg->q0[j];
    }
    s->base_dir[0] = -1.0;
    s->base_dir[1] = 0.0;
    for (j = 0; j < NAV_MAX_GOALS; ++j)
        s->goal_time[j] = -1.0;
}

/* ---------------------------------------------------------------- body mode (core.py) */

/* Controller._goal_in_front: weight in [0, 1] of the tip's field in the PD-stop zone. */
static double goal_in_front(const nav_config *cfg, const double r_o[3], const double r_g[3])
{
    double gg = r_g[0] * r_g[0] + r_g[1] * r_g[1] + r_g[2] * r_g[2], rho, g_n, spare, w;
    if (gg >= cfg->r_gl * cfg->r_gl)
        return 1.0;
    rho = sqrt(r_o[0] * r_o[0] + r_o[1] * r_o[1] + r_o[2] * r_o[2]);
    if (rho == 0.0)
        return 1.0;
    g_n = (r_g[0] * r_o[0] + r_g[1] * r_o[1] + r_g[2] * r_o[2]) / rho;
    g_n = g_n > 0.0 ? g_n : 0.0; /* max(0.0, g_n) */
    spare = rho - g_n - cfg->r - GOAL_CLEAR_M;
    if (spare <= 0.0)
        return 1.0;
    w = 1.0 - spare / GOAL_CLEAR_RAMP_M;
    return w > 0.0 ? w : 0.0; /* max(0.0, w) */
}

/* Controller._distal_field: readings on the distal segment also act on xdot. */
static void distal_field(const nav_config *cfg, const body_reading *rd, int n, double length, double xd[3],
                         const double r_g[3])
{
    const double dt = cfg->dt;
    int i;
    for (i = 0; i < n; ++i) {
        double sig = length > 0 ? rd[i].s / length : 0.0, w;
        if (sig < DISTAL || sig >= 1.0 - BODY_TIP_END)
            continue;
        w = (sig - DISTAL) / (1.0 - DISTAL);
        if (cfg->field == NAV_FIELD_MFI) {
            mfi_turn(rd[i].r_o, xd, r_g, w * cfg->c, cfg->r_l, dt, cfg->clearance_radius);
        } else {
            double Fa[3];
            efp_force(rd[i].r_o, cfg->c_e, cfg->r_l, cfg->efp_cap, cfg->clearance_radius, Fa);
            xd[0] += w * Fa[0] * dt;
            xd[1] += w * Fa[1] * dt;
            xd[2] += w * Fa[2] * dt;
        }
    }
}

static void mat36_vec(const double Ji[18], const double v[6], double out[3])
{
    int i, j;
    for (i = 0; i < 3; ++i) {
        double a = 0.0;
        for (j = 0; j < 6; ++j)
            a += Ji[6 * i + j] * v[j];
        out[i] = a;
    }
}

static void set_body(nav_state *s, const body_reading *b)
{
    s->has_body = 1;
    memcpy(s->body_point, b->point, sizeof s->body_point);
    s->body_s = b->s;
}

/* Controller._safety_step: body points closer than they may be take priority (in place on qdot). */
static void safety_step(const nav_config *cfg, nav_state *s, const body_reading *const *jr, const double (*jac)[18],
                        int nj, const double J[18], double qdot[6], const double q[6])
{
    double lead[6], Nrows[NAV_MAX_OBSTACLES * 6], deficits[NAV_MAX_OBSTACLES], dq[6], span[6];
    int acting[NAV_MAX_OBSTACLES], na = 0, i, j;
    for (j = 0; j < 6; ++j)
        lead[j] = s->q_cmd[j] - q[j];
    for (i = 0; i < nj; ++i) {
        const body_reading *rd = jr[i];
        double rho = rd->distance, n[3], a[6], d, al, aq, excess;
        if (rho <= 0.0)
            continue;
        for (j = 0; j < 3; ++j)
            n[j] = rd->r_o[j] / rho;
        for (j = 0; j < 6; ++j)
            a[j] = n[0] * jac[i][j] + n[1] * jac[i][6 + j] + n[2] * jac[i][12 + j];
        d = (rd->inside ? -rho : rho) - cfg->r;
        al = 0.0;
        aq = 0.0;
        for (j = 0; j < 6; ++j) {
            al += a[j] * lead[j];
            aq += a[j] * qdot[j];
        }
        d -= al > 0.0 ? al : 0.0; /* max(0.0, a @ lead) */
        excess = aq - cfg->k_safe * (d - cfg->d_stop);
        if (excess > 0.0) {
            memcpy(&Nrows[6 * na], a, sizeof a);
            deficits[na] = excess;
            acting[na++] = i;
        }
    }
    if (na == 0)
        return;
    for (j = 0; j < 6; ++j)
        span[j] = cfg->q_max[j] - cfg->q_min[j];
    if (!body_safety_correction(J, span, na, Nrows, deficits, s->q_cmd, qdot, cfg->dt, cfg->q_min, cfg->q_max, dq))
        return;
    s->safety_active = na;
    set_body(s, jr[acting[0]]); /* acting first, then the far field's readings */
    for (j = 0; j < 6; ++j)
        qdot[j] = qdot[j] + dq[j];
}

/* Controller._body_step: the far-field null-space correction of qdot, then the safety layer. */
static void body_step(const nav_config *cfg, nav_state *s, const body_reading *rd, int n, double length,
                      const double *J_body, const double J[18], double qdot[6], const double r_g[3],
                      const double q[6])
{
    const double dt = cfg->dt;
    const body_reading *jr[NAV_MAX_OBSTACLES];
    double jac[NAV_MAX_OBSTACLES][18], rows[BODY_MAX_ROWS * 6], errs[BODY_MAX_ROWS], qdot0[6];
    double s_max = (1.0 - BODY_TIP_END) * length;
    int nj = 0, nr = 0, first_used = -1, i, j;
    s->has_body = 0;
    s->body_alpha = 1.0;
    s->safety_active = 0;
    if (n == 0)
        return;
    memcpy(qdot0, qdot, sizeof qdot0);
    for (i = 0; i < n; ++i) {
        double *Ji = jac[nj], v[3], e[3];
        if (rd[i].s >= s_max)
            continue; /* the tip end: the tip's own sensor acts */
        body_jacobian_at(J_body, NAV_N_BODY, length > 0 ? rd[i].s / length : 0.0, Ji);
        jr[nj++] = &rd[i];
        mat36_vec(Ji, qdot0, v);
        if (cfg->field == NAV_FIELD_MFI) {
            double v2[3];
            memcpy(v2, v, sizeof v2);
            mfi_turn(rd[i].r_o, v2, r_g, cfg->c, cfg->r_l, dt, cfg->clearance_radius);
            for (j = 0; j < 3; ++j)
                e[j] = v2[j] - v[j];
        } else {
            double Fa[3];
            efp_force(rd[i].r_o, cfg->c_e, cfg->r_l, cfg->efp_cap, cfg->clearance_radius, Fa);
            for (j = 0; j < 3; ++j)
                e[j] = Fa[j] * dt;
        }
        if (e[0] == 0.0 && e[1] == 0.0 && e[2] == 0.0)
            continue; /* not np.any(e) */
        memcpy(&rows[6 * 3 * nr], Ji, sizeof(double) * 18);
        memcpy(&errs[3 * nr], e, sizeof e);
        if (first_used < 0)
            first_used = i;
        ++nr;
    }
    if (nr > 0) {
        double span[6], delta[6], alpha;
        for (j = 0; j < 6; ++j)
            span[j] = cfg->q_max[j] - cfg->q_min[j];
        if (body_guarded_correction(J, span, 3 * nr, rows, errs, s->q_cmd, qdot0, dt, cfg->t_lo, cfg->t_hi, delta,
                                    &alpha)) {
            s->body_alpha = alpha;
            set_body(s, &rd[first_used]);
            for (j = 0; j < 6; ++j)
                qdot[j] = qdot0[j] + delta[j];
        }
    }
    if (cfg->safety && nj > 0)
        safety_step(cfg, s, jr, (const double(*)[18])jac, nj, J, qdot, q);
}

/* Controller._check_start: the start body's tube must be clear of every obstacle. */
static int check_start(const nav_config *cfg, nav_state *s, const body_reading *rd, int n)
{
    int i;
    for (i = 0; i < n; ++i) {
        double d = rd[i].distance;
        if (rd[i].inside || d < cfg->r) {
            s->start_obstacle = rd[i].index;
            s->start_s = rd[i].s;
            s->start_clearance = rd[i].inside ? -(d + cfg->r) : d - cfg->r;
            return NAV_START_TOUCH;
        }
    }
    return NAV_STEP_OK;
}

int nav_step(const nav_config *cfg, nav_state *s, const double q[6], const double xt[3],
             const double J[18], double kappa, double phi, double length, const double *J_body)
{
    const double dt = cfg->dt;
    const int body = cfg->avoidance == NAV_AVOID_BODY;
    double *xd = s->xdot;
    const double *gp = cfg->goal_pos[s->goal_index];
    double r_g[3], F[3], qdot[6];
    body_reading readings[NAV_MAX_OBSTACLES];
    int nread = 0, j;

    /* (1) goal error, goal switching */
    r_g[0] = gp[0] - xt[0];
    r_g[1] = gp[1] - xt[1];
    r_g[2] = gp[2] - xt[2];
    if (!s->done) {
        double dist = sqrt(r_g[0] * r_g[0] + r_g[1] * r_g[1] + r_g[2] * r_g[2]);
        double speed = sqrt(xd[0] * xd[0] + xd[1] * xd[1] + xd[2] * xd[2]);
        while (dist < cfg->goal_tol[s->goal_index] && speed < cfg->v_reached) {
            s->goal_time[s->goal_index] = (double)s->k * dt;
            if (s->goal_index + 1 == cfg->n_goals) {
                s->done = 1;
                break;
            }
            s->goal_index += 1;
            xd[0] = xd[1] = xd[2] = 0.0;
            speed = 0.0;
            gp = cfg->goal_pos[s->goal_index];
            r_g[0] = gp[0] - xt[0];
            r_g[1] = gp[1] - xt[1];
            r_g[2] = gp[2] - xt[2];
            dist = sqrt(r_g[0] * r_g[0] + r_g[1] * r_g[1] + r_g[2] * r_g[2]);
        }
    }

    /* (2) task-space force, (3) its integration into xdot */
    go_to_goal_force(cfg, r_g, xd, F);
    xd[0] += F[0] * dt;
    xd[1] += F[1] * dt;
    xd[2] += F[2] * dt;
    s->sensed = sense(cfg, xt[0], xt[1], xt[2], s->r_o);
    if (body) {
        nread = body_sense(cfg, q[0], q[1], kappa, phi, length, readings);
        if (s->k == 0 && check_start(cfg, s, readings, nread) != NAV_STEP_OK)
            return NAV_START_TOUCH;
        distal_field(cfg, readings, nread, length, xd, r_g);
    }
    if (!s->sensed) {
        s->r_o[0] = s->r_o[1] = s->r_o[2] = 0.0;
    } else if (body) {
        double w = goal_in_front(cfg, s->r_o, r_g);
        if (w <= 0.0) {
            /* the straight way to the goal keeps the tube clear of this obstacle */
        } else if (cfg->field == NAV_FIELD_MFI) {
            mfi_turn(s->r_o, xd, r_g, w < 1.0 ? w * cfg->c : cfg->c, cfg->r_l, dt, cfg->clearance_radius);
        } else {
            double Fa[3];
            efp_force(s->r_o, cfg->c_e, cfg->r_l, cfg->efp_cap, cfg->clearance_radius, Fa);
            xd[0] += w * Fa[0] * dt;
            xd[1] += w * Fa[1] * dt;
            xd[2] += w * Fa[2] * dt;
        }
    } else if (cfg->field == NAV_FIELD_MFI) {
        mfi_turn(s->r_o, xd, r_g, cfg->c, cfg->r_l, dt, cfg->clearance_radius);
    } else {
        double Fa[3];
        efp_force(s->r_o, cfg->c_e, cfg->r_l, cfg->efp_cap, cfg->clearance_radius, Fa);
        xd[0] += Fa[0] * dt;
        xd[1] += Fa[1] * dt;
        xd[2] += Fa[2] * dt;
    }

    /* (4) redundancy resolution (body mode: 4b, the body's corrections) */
    resolve(J, cfg->s2, xd, s->z, cfg->lambda, qdot);
    if (body)
        body_step(cfg, s, readings, nread, length, J_body, J, qdot, r_g, q);
    memcpy(s->qdot, qdot, sizeof qdot);

    /* (5) null-space targets and z (eq. 18) */
    targets(cfg, s, q, gp, kappa, s->q_cmd[5], s->q_T);
    for (j = 0; j < 6; ++j)
        s->z[j] = qdot[j] + (-cfg->K_Pz * (q[j] - s->q_T[j]) - cfg->K_Dz * qdot[j]) * dt;

    /* (6) integrate the set-points (anti-windup bounds) */
    for (j = 0; j < 6; ++j) {
        double v = s->q_cmd[j] + qdot[j] * dt;
        s->q_cmd[j] = v < cfg->c_lo[j] ? cfg->c_lo[j] : (v > cfg->c_hi[j] ? cfg->c_hi[j] : v);
    }
    s->k += 1;
    return NAV_STEP_OK;
}
