/* tube_closest.c -- the tube's closest approach over a recording, compiled.
 *
 * The kernel of softarm_fmu.world.clearance.tube_closest for rectangles and boxes
 * (spheres are closed form: numpy computes them for tube_closest, and softarm_tube_recording,
 * the whole of a recording in one call, in C with numpy's operations), loaded by
 * softarm_fmu/world/tube_kernel.py.
 * It repeats the numpy code operation for operation -- the arc point (_arc_xyz), the
 * signed distances (_sd_kernel), the samples and their 1-Lipschitz bounds (_sample), the
 * brackets of the sampled minima (_refine_sampled), the tangent-plane proof at an arc end
 * (_end_is_minimum, _grad_kernel) and the bounded Brent search (_refine_triples) -- so every
 * value it refines is the value numpy computes (glibc's sin, cos and sqrt are those numpy
 * calls).  Only the order differs: a configuration's coarse samples first, then the
 * configurations in increasing order of their proven lower bound, each sampled finely (first at
 * rotated points, for a bound only) and refined only while its bound can still reach the
 * smallest value found (plus `margin`); the rest cannot hold the minimum.
 *
 * C99, no global state, no allocation that outlives a call.
 */
#include <math.h>
#include <stdlib.h>

#include "obstacle_geometry.h"

#define TC_RECT 1
#define TC_BOX 2
/* doubles per obstacle in `par`: rectangle c[3] u[3] v[3] n[3] ha hb; box c[3] h[3] */
#define TC_PAR 14

static const double GOLD = 0.38196601125010515; /* (3 - sqrt 5) / 2 */
static const double KAPPA_TINY = 1e-100;
enum { MAX_ITER = 200 };

typedef struct {
    int kind;
    const double *p;
} obstacle;

typedef struct {
    double bx, by, kappa, cphi, sphi, l;
} config;

/* Configuration k of the caller's arrays (the bending plane's cosine and sine once). */
static config config_at(long k, const double *bx, const double *by, const double *kappa, const double *phi,
                        const double *l) {
    config c = {bx[k], by[k], kappa[k], cos(phi[k]), sin(phi[k]), l[k]};
    return c;
}

/* cfg[k], its sine and cosine computed on first use (cphi NaN until then) */
static const config *configure(config *cfg, long k, const double *bx, const double *by, const double *kappa,
                               const double *phi, const double *l) {
    if (isnan(cfg[k].cphi)) cfg[k] = config_at(k, bx, by, kappa, phi, l);
    return &cfg[k];
}

static double dmax(double a, double b) { return a > b ? a : (b > a ? b : a); }
static double dmin(double a, double b) { return a < b ? a : (b < a ? b : a); }

static void arc_xyz(const config *c, double s, double *X, double *Y, double *Z) {
    int tiny = c->kappa < KAPPA_TINY;
    double k = tiny ? 1.0 : c->kappa;
    double psi = 0.5 * k * s;
    double sp = sin(psi), cp = cos(psi);
    double two_sp_k = 2.0 * sp / k;
    double r = tiny ? 0.0 : two_sp_k * sp;
    *Z = tiny ? s : two_sp_k * cp;
    *X = c->bx + r * c->cphi;
    *Y = c->by + r * c->sphi;
}

static double tc_sd(const obstacle *o, double X, double Y, double Z) {
    const double *p = o->p;
    double dx = X - p[0], dy = Y - p[1], dz = Z - p[2];
    if (o->kind == TC_RECT) {
        double ea = dmax(fabs(dx * p[3] + dy * p[4] + dz * p[5]) - p[12], 0.0);
        double eb = dmax(fabs(dx * p[6] + dy * p[7] + dz * p[8]) - p[13], 0.0);
        double w = dx * p[9] + dy * p[10] + dz * p[11];
        return sqrt(ea * ea + eb * eb + w * w);
    }
    dx = fabs(dx) - p[3];
    dy = fabs(dy) - p[4];
    dz = fabs(dz) - p[5];
    double ox = dmax(dx, 0.0), oy = dmax(dy, 0.0), oz = dmax(dz, 0.0);
    double inside = dmin(dmax(dmax(dx, dy), dz), 0.0);
    return sqrt(ox * ox + oy * oy + oz * oz) + inside;
}

static double sd_at(const obstacle *o, const config *c, double s) {
    double X, Y, Z;
    arc_xyz(c, s, &X, &Y, &Z);
    return tc_sd(o, X, Y, Z);
}

/* grad sd where sd > 0 (the unit vector from the closest point), NaN elsewhere */
static void grad(const obstacle *o, double X, double Y, double Z, double *gx, double *gy, double *gz) {
    double e[3];
    closest_offset(o->kind, o->p, X, Y, Z, e); /* TC_RECT, TC_BOX are OD_RECT, OD_BOX */
    double n = sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2]);
    double k = n > 0.0 ? 1.0 / n : NAN;
    *gx = e[0] * k;
    *gy = e[1] * k;
    *gz = e[2] * k;
}

/* 1 if the bracket of width h at the arc end s (0 where at_start, else l) has its minimum there */
static int end_is_minimum(const obstacle *o, const config *c, double s, double h, int at_start) {
    double X, Y, Z, gx, gy, gz;
    arc_xyz(c, s, &X, &Y, &Z);
    double th = c->kappa * s;
    double st = sin(th), ct = cos(th);
    grad(o, X, Y, Z, &gx, &gy, &gz);
    double ge = gx * c->cphi + gy * c->sphi;
    double gt = ge * st + gz * ct;
    double gn = ge * ct - gz * st;
    double into = at_start ? gt : -gt;
    double half = 0.5 * c->kappa * h;
    double t = dmin(half, 1.5);
    double tn = sin(t) / cos(t);
    return (into >= 0.0) && (into + gn * tn >= 0.0) && (half < 1.5) && isfinite(gt);
}

/* n samples f[j] = tc_sd(p(l j / (n - 1))); returns their 1-Lipschitz lower bound over the arc */
static double sample(const obstacle *o, const config *c, int n, double *f, double *h_out) {
    double h = c->l / (double)(n - 1);
    double lb = INFINITY;
    for (int j = 0; j < n; j++) {
        f[j] = sd_at(o, c, c->l * ((double)j / (double)(n - 1)));
        if (j > 0) lb = dmin(lb, f[j - 1] + f[j] - h);
    }
    *h_out = h;
    return n > 1 ? 0.5 * lb : f[0];
}

/* Relative bound of the error of rotated_points' points against arc_xyz's (rounding of the rotation
 * recurrence: about 1e-15 of the coordinates' size after the 33 steps of the fine samples), far
 * below the margin of the search. */
static const double COARSE_SLACK = 1e-13;

/* The n points p(l j / (n - 1)) of the coarse pass and the fine pre-check, pts[6 j ..] = (X, Y, Z, and
 * the arc's unit tangent there), by rotating (sin psi, cos psi) by the step angle instead of a sine
 * and cosine per point: not arc_xyz's numbers but within COARSE_SLACK (1 + |bx| + |by| + l) of them,
 * which only bounds and excludes (the values refined are arc_xyz's).  The tangent at arc length s is
 * (sin th cos phi, sin th sin phi, cos th), th = kappa s = 2 psi. */
static void rotated_points(const config *c, int n, double *pts) {
    int tiny = c->kappa < KAPPA_TINY;
    double k = tiny ? 1.0 : c->kappa;
    double step = 0.5 * k * (c->l / (double)(n - 1));
    double ss = sin(step), cs = cos(step), sp = 0.0, cp = 1.0;
    for (int j = 0; j < n; j++) {
        double s = c->l * ((double)j / (double)(n - 1));
        double two_sp_k = 2.0 * sp / k;
        double r = tiny ? 0.0 : two_sp_k * sp;
        double *q = pts + 6 * j;
        q[0] = c->bx + r * c->cphi;
        q[1] = c->by + r * c->sphi;
        q[2] = tiny ? s : two_sp_k * cp;
        double sth = tiny ? 0.0 : 2.0 * sp * cp;
        q[3] = sth * c->cphi;
        q[4] = sth * c->sphi;
        q[5] = tiny ? 1.0 : cp * cp - sp * sp;
        double sn = sp * cs + cp * ss;
        cp = cp * cs - sp * ss;
        sp = sn;
    }
}

static double slack_of(const config *c) { return COARSE_SLACK * (1.0 + fabs(c->bx) + fabs(c->by) + c->l); }

static double sgn_times(double s, double x) { return s > 0.0 ? x : (s < 0.0 ? -x : 0.0); }

/* The derivative along the unit vector t of the distance d > 0 at the point p = q[0..2] outside the
 * obstacle: the gradient (p - its closest point) / d, dotted with t. */
static double slope(const obstacle *o, const double *q, double d, const double *t) {
    const double *p = o->p;
    double dx = q[0] - p[0], dy = q[1] - p[1], dz = q[2] - p[2];
    if (o->kind == TC_RECT) {
        double a = dx * p[3] + dy * p[4] + dz * p[5], b = dx * p[6] + dy * p[7] + dz * p[8];
        double ea = sgn_times(a, dmax(fabs(a) - p[12], 0.0)), eb = sgn_times(b, dmax(fabs(b) - p[13], 0.0));
        double w = dx * p[9] + dy * p[10] + dz * p[11];
        return (ea * (p[3] * t[0] + p[4] * t[1] + p[5] * t[2]) + eb * (p[6] * t[0] + p[7] * t[1] + p[8] * t[2])
                + w * (p[9] * t[0] + p[10] * t[1] + p[11] * t[2])) / d;
    }
    double ox = sgn_times(dx, dmax(fabs(dx) - p[3], 0.0)), oy = sgn_times(dy, dmax(fabs(dy) - p[4], 0.0));
    double oz = sgn_times(dz, dmax(fabs(dz) - p[5], 0.0));
    return (ox * t[0] + oy * t[1] + oz * t[2]) / d;
}

/* A lower bound of the distance over the arc between two points a length h apart with distances f0,
 * f1 and slopes a0, a1 along the arc (NaN: none).  Always the 1-Lipschitz bound (f0 + f1 - h) / 2;
 * where both points are outside, also the convexity bound: the signed distance to a convex obstacle
 * is convex, so it lies above its tangent planes, d(x) >= f_i + n_i . (x - p_i); the arc leaves its
 * tangent line by at most kappa u^2 over a length u (for kappa u <= 3), so over the piece
 * d >= max(f0 + a0 u, f1 - a1 (h - u)) - kappa h^2, whose smallest value is at u = 0, u = h or where
 * the two lines cross.  That is a few tenths of a millimetre loose where the 1-Lipschitz bound is
 * h / 2 (4 mm for the fine samples of a 25 cm arm). */
static double piece_bound(double f0, double a0, double f1, double a1, double h, double kappa) {
    double lip = 0.5 * (f0 + f1 - h);
    if (!(f0 > 0.0 && f1 > 0.0 && isfinite(a0) && isfinite(a1) && kappa * h <= 3.0))
        return lip;
    double m = dmin(dmax(f0, f1 - a1 * h), dmax(f0 + a0 * h, f1));
    if (a0 != a1) {
        double u = (f1 - a1 * h - f0) / (a0 - a1);
        if (u > 0.0 && u < h) m = dmin(m, f0 + a0 * u);
    }
    return dmax(lip, m - kappa * h * h);
}

/* The lower bound over the arc of configuration c from its n rotated points pts (their distances into
 * f): the least piece_bound of consecutive points, less `slack`, as the points are within slack of
 * the arc's; lowers *upper to each distance plus `slack`. */
static double rotated_bound(const obstacle *o, const config *c, int n, const double *pts, double *f,
                            double *upper) {
    double h = c->l / (double)(n - 1), lb = INFINITY, slack = slack_of(c), a_prev = NAN;
    double kappa = c->kappa < KAPPA_TINY ? 0.0 : c->kappa;
    for (int j = 0; j < n; j++) {
        const double *q = pts + 6 * j;
        f[j] = tc_sd(o, q[0], q[1], q[2]);
        *upper = dmin(*upper, f[j] + slack);
        double a = f[j] > 0.0 ? slope(o, q, f[j], q + 3) : NAN;
        if (j > 0) lb = dmin(lb, piece_bound(f[j - 1], a_prev, f[j], a, h, kappa));
        a_prev = a;
    }
    return (n > 1 ? lb : f[0]) - slack;
}

/* The bounded Brent search of one bracketing triple (_refine_triples, element by element).
 * Every third step, a bracket whose 1-Lipschitz lower bound exceeds *upper + margin stops
 * with +inf (it cannot hold the minimum). */
static void brent(const obstacle *o, const config *c, double a, double x, double b, double fa, double fx,
                  double fb, double tol, const double *upper, double margin, double *x_out, double *f_out) {
    double delta = 0.25 * tol;
    double e_prev = b - a, d_last = b - a, w_mark = b - a;
    for (int it = 0; it < MAX_ITER; it++) {
        if (!(b - a > tol)) break;
        int force = 0;
        if (it % 3 == 2) {
            double lb = dmin(fa + fx - (x - a), fx + fb - (b - x)) * 0.5;
            if (lb > *upper + margin) {
                *x_out = x;
                *f_out = INFINITY;
                return;
            }
            force = (b - a) > 0.5 * w_mark;
            w_mark = b - a;
        }
        double xa = x - a, xb = x - b, bx_ = b - x;
        double dfb = fx - fb, dfa = fx - fa;
        double num = xa * xa * dfb - xb * xb * dfa;
        double den = 2.0 * (xa * dfb - xb * dfa);
        double step = -num / den;
        int right = bx_ >= xa;
        double u_par = x + step;
        int use_par = isfinite(step) && (fabs(step) < 0.5 * fabs(e_prev)) && (u_par > a + delta)
                      && (u_par < b - delta) && !force;
        if (!use_par) step = right ? GOLD * bx_ : -GOLD * xa;
        if (fabs(step) < delta) step = right ? delta : -delta;
        e_prev = use_par ? d_last : (right ? bx_ : xa);
        d_last = step;
        double u = x + step;
        double fu = sd_at(o, c, u);
        int better = fu < fx;
        int hi = u > x;
        double moved = better ? x : u, f_moved = better ? fx : fu;
        if (better == hi) {
            a = moved;
            fa = f_moved;
        } else {
            b = moved;
            fb = f_moved;
        }
        if (better) {
            x = u;
            fx = fu;
        }
    }
    *x_out = x;
    *f_out = fx;
}

/* The refinement of one sampled configuration (_refine_sampled): the n_brackets lowest sampled
 * local minima, each proven at an arc end or searched; the smallest result (first among equal). */
static void refine(const obstacle *o, const config *c, const double *f, int n, double h, int n_brackets,
                   double tol, const double *upper, double margin, int *jbuf, double *s_out, double *d_out) {
    int k = n_brackets < n ? n_brackets : n;
    /* stable selection of the k lowest keys (key = f at a sampled local minimum, else inf) */
    for (int c_ = 0; c_ < k; c_++) {
        int best = -1;
        double kb = INFINITY;
        for (int j = 0; j < n; j++) {
            int taken = 0;
            for (int q = 0; q < c_; q++) taken |= jbuf[q] == j;
            if (taken) continue;
            double left = j > 0 ? f[j - 1] : INFINITY, right = j < n - 1 ? f[j + 1] : INFINITY;
            double key = (f[j] <= left && f[j] <= right) ? f[j] : INFINITY;
            if (best < 0 || key < kb) {
                best = j;
                kb = key;
            }
        }
        jbuf[c_] = best;
        jbuf[n + c_] = isfinite(kb) || c_ == 0; /* valid */
    }
    double f0 = f[jbuf[0]];
    double s_best = 0.0, d_best = INFINITY;
    for (int c_ = 0; c_ < k; c_++) {
        int j = jbuf[c_];
        double fx = f[j];
        if (!jbuf[n + c_] || !(fx - h <= f0)) continue;
        int jm = j > 0 ? j - 1 : 0, jp = j < n - 1 ? j + 1 : n - 1;
        double xr = (double)j * h, fr = fx;
        int searched = 1;
        if (j == 0 || j == n - 1) searched = !end_is_minimum(o, c, xr, h, j == 0);
        if (searched)
            brent(o, c, (double)jm * h, xr, (double)jp * h, f[jm], fx, f[jp], tol, upper, margin, &xr, &fr);
        if (fr < d_best) {
            d_best = fr;
            s_best = xr;
        }
    }
    *s_out = s_best;
    *d_out = d_best;
}

typedef struct {
    double lb;
    long k;
    long m;
} candidate;

static int by_bound(const void *pa, const void *pb) {
    const candidate *a = pa, *b = pb;
    return (a->lb > b->lb) - (a->lb < b->lb);
}

/* How far the arc of configuration b strays from that of configuration a: every point of b's arc is
 * within this distance of a point of a's arc, so b's distance to an obstacle is at least a's less
 * it (the distance is 1-Lipschitz).  With p(s) = (bx + rho(s) cos phi, by + rho(s) sin phi, z(s))
 * and (rho, z)(s) = int_0^s (sin kappa t, cos kappa t) dt, the point s of both arcs (s up to the
 * shorter length) is apart by at most |d base| + (s^2 / 2) |d kappa| (the derivative of (rho, z)
 * in kappa is at most int_0^s t dt) + rho_a(s) |d phi| (rho_a(s) <= min(s, kappa_a s^2 / 2));
 * b's points past a's length are within their arc length of b's point there.  L, the longer
 * length, bounds s.  With a relative and an absolute slack far above the rounding of the points
 * (and of the base's distance, whose square can underflow below 1e-154 m: the absolute slack). */
static double drift(const double *bx, const double *by, const double *kappa, const double *phi,
                    const double *l, long a, long b) {
    double L = dmax(l[a], l[b]);
    double rho = dmin(L, 0.5 * kappa[a] * L * L);
    double ex = bx[b] - bx[a], ey = by[b] - by[a]; /* sqrt, not hypot (3 times slower): within the slack */
    double d = sqrt(ex * ex + ey * ey) + 0.5 * L * L * fabs(kappa[b] - kappa[a]) +
               rho * fabs(phi[b] - phi[a]) + dmax(l[b] - l[a], 0.0);
    return d * (1.0 + 1e-9) + 1e-12 * (1.0 + fabs(bx[a]) + fabs(by[a]) + L);
}

/* The closest approach per obstacle over P configurations.
 *
 * Obstacle m (kind[m] TC_RECT or TC_BOX, parameters par[TC_PAR m ...]) gets best_v[m] = the
 * smallest refined distance minus r over the configurations that can hold the minimum, at
 * configuration best_k[m] (the first among equal) and arc length best_s[m]; +inf and -1 where
 * none can.  `upper` is a value the minimum is known not to exceed (the spheres' closest
 * distance, +inf without spheres).  hint: a configuration sampled first (-1: none; any
 * value gives the same result).  n_coarse: samples of the coarse pass (every 4th of
 * n_samples), 0 for none.  Returns 0, or -1 if memory ran out (nothing is then written). */
int softarm_tube_closest(long P, const double *bx, const double *by, const double *kappa, const double *phi,
                         const double *l, long M, const int *kind, const double *par, double r,
                         double upper, long hint, int n_samples, int n_coarse, int n_brackets, double tol,
                         double margin, double *best_v, long *best_k, double *best_s) {
    long n_cand = P * M;
    candidate *cand = malloc((size_t)(n_cand > 0 ? n_cand : 1) * sizeof *cand);
    config *cfg = malloc((size_t)(P > 0 ? P : 1) * sizeof *cfg);
    int nbuf = n_samples > n_coarse ? n_samples : n_coarse;
    double *f = malloc((size_t)nbuf * sizeof *f);
    int *jbuf = malloc((size_t)(2 * n_samples + 2) * sizeof *jbuf);
    double *pts = malloc((size_t)(6 * (n_coarse > 0 ? n_coarse : 1)) * sizeof *pts);
    double *fpts = malloc((size_t)(6 * n_samples) * sizeof *fpts);
    long *anchor = malloc((size_t)(M > 0 ? M : 1) * sizeof *anchor);
    if (!cand || !cfg || !f || !jbuf || !pts || !fpts || !anchor) {
        free(cand);
        free(cfg);
        free(f);
        free(jbuf);
        free(pts);
        free(fpts);
        free(anchor);
        return -1;
    }
    /* the configurations' bending-plane sines and cosines when first sampled (drift needs none):
     * most configurations are excluded by drift alone */
    for (long k = 0; k < P; k++) cfg[k].cphi = NAN;
    double h;
    for (long m = 0; m < M; m++) {
        best_v[m] = INFINITY;
        best_k[m] = -1;
        best_s[m] = 0.0;
        anchor[m] = -1;
    }
    /* the coarse bound of every configuration and obstacle, or one implied by a computed one: a
     * configuration whose arc strays from an earlier one's (its obstacle's anchor) by less than that
     * one's bound exceeds `upper` (+ margin) gets the difference, a lower bound that cannot hold the
     * minimum either, without its samples.  The hint's configuration (the caller's guess of the
     * closest one, -1: none) is sampled first, so that `upper` is low from the start. */
    for (long i = -1; i < P; i++) {
        long k = i < 0 ? hint : i;
        if (k < 0 || k >= P || (i >= 0 && k == hint)) continue;
        int have_pts = 0;
        for (long m = 0; m < M; m++) {
            candidate *cd = &cand[m * P + k];
            cd->k = k;
            cd->m = m;
            cd->lb = -INFINITY;
            if (!n_coarse) continue;
            long a = anchor[m];
            if (a >= 0) {
                double implied = cand[m * P + a].lb - drift(bx, by, kappa, phi, l, a, k);
                if (implied > upper + margin) {
                    cd->lb = implied;
                    continue;
                }
            }
            if (!have_pts) { /* the coarse samples' points once per configuration, for every obstacle */
                configure(cfg, k, bx, by, kappa, phi, l);
                rotated_points(&cfg[k], n_coarse, pts);
                have_pts = 1;
            }
            obstacle o = {kind[m], par + TC_PAR * m};
            cd->lb = rotated_bound(&o, &cfg[k], n_coarse, pts, f, &upper);
            anchor[m] = k;
        }
    }
    /* only the candidates that can still hold the minimum are sorted (`upper` only falls from
     * here): the loop below would stop before any other */
    long n_keep = 0;
    for (long i = 0; i < n_cand; i++)
        if (cand[i].lb <= upper + margin) cand[n_keep++] = cand[i];
    qsort(cand, (size_t)n_keep, sizeof *cand, by_bound);
    for (long i = 0; i < n_keep; i++) {
        const candidate *cd = &cand[i];
        if (cd->lb > upper + margin) break; /* sorted: none of the rest can hold the minimum */
        obstacle o = {kind[cd->m], par + TC_PAR * cd->m};
        const config *c = configure(cfg, cd->k, bx, by, kappa, phi, l);
        /* the fine samples' bound from rotated points first, without a sine and cosine per point:
         * most configurations the coarse bound lets through end here; their exact samples could
         * not have lowered `upper`, being above it (n_samples >= 2, checked by the caller) */
        rotated_points(c, n_samples, fpts);
        if (rotated_bound(&o, c, n_samples, fpts, f, &upper) > upper + margin) continue;
        double lb = sample(&o, c, n_samples, f, &h);
        for (int j = 0; j < n_samples; j++) upper = dmin(upper, f[j]);
        if (lb > upper + margin) continue;
        double s, d;
        refine(&o, c, f, n_samples, h, n_brackets, tol, &upper, margin, jbuf, &s, &d);
        upper = dmin(upper, d);
        double v = d - r;
        if (v < best_v[cd->m] || (v == best_v[cd->m] && cd->k < best_k[cd->m])) {
            best_v[cd->m] = v;
            best_k[cd->m] = cd->k;
            best_s[cd->m] = s;
        }
    }
    free(cand);
    free(cfg);
    free(f);
    free(jbuf);
    free(pts);
    free(fpts);
    free(anchor);
    return 0;
}

/* drift() of configuration 1 from configuration 0 of the caller's two-element arrays (for tests). */
double softarm_tube_drift(const double *bx, const double *by, const double *kappa, const double *phi,
                          const double *l) {
    return drift(bx, by, kappa, phi, l, 0, 1);
}

/* The lower bound softarm_tube_closest proves for each of P configurations over one obstacle
 * (kind, par) from n rotated points (the coarse pass's and the fine pre-check's bound, n >= 2),
 * into lb[P]: for tests of its soundness.  Returns 0, or -1 if memory ran out. */
int softarm_tube_bounds(long P, const double *bx, const double *by, const double *kappa, const double *phi,
                        const double *l, int kind, const double *par, int n, double *lb) {
    double *pts = malloc((size_t)(6 * (n > 1 ? n : 2)) * sizeof *pts);
    double *f = malloc((size_t)(n > 1 ? n : 2) * sizeof *f);
    if (!pts || !f || n < 2) {
        free(pts);
        free(f);
        return -1;
    }
    obstacle o = {kind, par};
    for (long k = 0; k < P; k++) {
        config c = config_at(k, bx, by, kappa, phi, l);
        double upper = INFINITY;
        rotated_points(&c, n, pts);
        lb[k] = rotated_bound(&o, &c, n, pts, f, &upper);
    }
    free(pts);
    free(f);
    return 0;
}

/* ---- a recording in one call: configurations, spheres and the search -------------------------- */

#define TC_SPHERE 0
static const double TWO_PI = 0x1.921fb54442d18p+2; /* 2.0 * math.pi */

/* x * x, numpy's `x ** 2` */
static double sq(double x) { return x * x; }

/* The arc's closest point to the sphere (centre c, radius rad) of configuration (bx, by, kappa,
 * phi, l): clearance._sphere_min's operations on one configuration; its distance, and s into *s. */
static double sphere_min(const double *c, double rad, double bx, double by, double kappa, double phi, double l,
                         double *s_out) {
    config cf = {bx, by, kappa, cos(phi), sin(phi), l};
    double wx = c[0] - bx, wy = c[1] - by, wz = c[2];
    double xp = wx * cf.cphi + wy * cf.sphi;
    double zp = wz + 0.0 * bx;
    double th_end = kappa * l;
    double alpha = atan2(kappa * zp, 1.0 - kappa * xp);
    int tiny = kappa < KAPPA_TINY;
    double ksafe = tiny ? 1.0 : kappa;
    double s_a = tiny ? zp : alpha / ksafe;
    double s_b = tiny ? INFINITY : (alpha + TWO_PI) / ksafe;
    int in_a = (alpha >= 0.0) && (s_a <= l) && (s_a >= 0.0);
    int in_b = (alpha < 0.0) && (alpha + TWO_PI <= th_end) && !tiny;
    double x1, y1, z1;
    arc_xyz(&cf, l, &x1, &y1, &z1);
    double d0 = sq(bx - c[0]) + sq(by - c[1]) + sq(0.0 * bx - c[2]);
    double d1 = sq(x1 - c[0]) + sq(y1 - c[1]) + sq(z1 - c[2]);
    double s = in_a ? s_a : (in_b ? s_b : (d1 < d0 ? l : 0.0));
    s = s > 0.0 ? s : 0.0; /* np.clip(s, 0.0, l): numpy's maximum, then minimum */
    s = s < l ? s : l;
    double X, Y, Z;
    arc_xyz(&cf, s, &X, &Y, &Z);
    *s_out = s;
    return sqrt(sq(X - c[0]) + sq(Y - c[1]) + sq(Z - c[2])) - rad;
}

/* The tube's closest approach over a recording, as clearance.tube_closest computes it from the
 * recorded arrays (metrics.tube_contact): the configurations are the recording's (base q[k, 0:2]
 * of rows q_stride doubles apart, kappa[k], l[k], and the bending plane phi[k], or where phi is
 * NULL atan2 of the last backbone point's offset from the first, body[k] holding K points:
 * metrics.recorded_phi); the spheres in closed form at every configuration, the upper bound of
 * the search over the others (kind TC_RECT or TC_BOX) by softarm_tube_closest; of all obstacles
 * the smallest distance - r, the first configuration and then obstacle among equal ones.
 * Into out[0] that value (+inf if none is finite), out[1] its arc length, km[0] its
 * configuration and km[1] its obstacle.  Returns 0; 1 if a configuration value is not finite or
 * kappa or l is negative, or P < 1 (the caller's checks name it; nothing is written); -1 if memory
 * ran out. */
int softarm_tube_recording(long P, const double *q, long q_stride, const double *kappa, const double *l,
                           const double *phi, const double *body, long K, long M, const int *kind,
                           const double *par, double r, long hint, int n_samples, int n_coarse, int n_brackets,
                           double tol, double margin, double *out, long *km) {
    if (P < 1 || (phi == NULL && K < 1)) return 1;
    double *cf = malloc((size_t)(3 * P) * sizeof *cf);
    double *v = malloc((size_t)(M > 0 ? 3 * M : 1) * sizeof *v);
    long *kk = malloc((size_t)(M > 0 ? 2 * M : 1) * sizeof *kk);
    int *okind = malloc((size_t)(M > 0 ? M : 1) * sizeof *okind);
    double *opar = malloc((size_t)(M > 0 ? TC_PAR * M : 1) * sizeof *opar);
    int rc = 0;
    if (!cf || !v || !kk || !okind || !opar) {
        rc = -1;
        goto done;
    }
    double *bx = cf, *by = cf + P, *ph = cf + 2 * P;
    for (long k = 0; k < P; k++) {
        bx[k] = q[k * q_stride];
        by[k] = q[k * q_stride + 1];
        if (phi != NULL) {
            ph[k] = phi[k];
        } else {
            const double *b0 = body + 3 * K * k, *b1 = b0 + 3 * (K - 1);
            ph[k] = atan2(b1[1] - b0[1], b1[0] - b0[0]);
        }
        if (!(isfinite(bx[k]) && isfinite(by[k]) && isfinite(kappa[k]) && isfinite(ph[k]) && isfinite(l[k])) ||
            kappa[k] < 0.0 || l[k] < 0.0) {
            rc = 1;
            goto done;
        }
    }
    double *vs = v, *ss = v + M, *vo = v + 2 * M;
    long *ks = kk, *ko = kk + M;
    double upper = INFINITY;
    long n_other = 0;
    for (long m = 0; m < M; m++) {
        vs[m] = INFINITY;
        ks[m] = -1;
        ss[m] = 0.0;
        if (kind[m] != TC_SPHERE) {
            okind[n_other] = kind[m];
            for (int j = 0; j < TC_PAR; j++) opar[TC_PAR * n_other + j] = par[TC_PAR * m + j];
            n_other++;
            continue;
        }
        const double *c = par + TC_PAR * m;
        for (long k = 0; k < P; k++) { /* the first smallest distance - r; the smallest distance for `upper` */
            double s, dm = sphere_min(c, c[3], bx[k], by[k], kappa[k], ph[k], l[k], &s);
            double dr = dm - r;
            if (ks[m] < 0 || dr < vs[m]) {
                vs[m] = dr;
                ks[m] = k;
                ss[m] = s;
            }
            upper = dmin(upper, dm);
        }
    }
    if (n_other > 0) {
        double *so = ss; /* reuse: the others' results are scattered below */
        double *vtmp = vo;
        long *ktmp = ko;
        double *stmp = malloc((size_t)n_other * sizeof *stmp);
        if (!stmp) {
            rc = -1;
            goto done;
        }
        int c_rc = softarm_tube_closest(P, bx, by, kappa, ph, l, n_other, okind, opar, r, upper, hint, n_samples,
                                        n_coarse, n_brackets, tol, margin, vtmp, ktmp, stmp);
        if (c_rc != 0) {
            free(stmp);
            rc = c_rc;
            goto done;
        }
        for (long m = 0, i = 0; m < M; m++) {
            if (kind[m] == TC_SPHERE) continue;
            vs[m] = vtmp[i];
            ks[m] = ktmp[i];
            so[m] = stmp[i];
            i++;
        }
        free(stmp);
    }
    long best = -1;
    for (long m = 0; m < M; m++) /* the smallest value; among equal ones the first configuration, then obstacle */
        if (ks[m] >= 0 && (best < 0 || vs[m] < vs[best] || (vs[m] == vs[best] && ks[m] < ks[best]))) best = m;
    if (best < 0 || !isfinite(vs[best])) {
        out[0] = INFINITY;
        out[1] = 0.0;
        km[0] = 0;
        km[1] = 0;
    } else {
        out[0] = vs[best];
        out[1] = ss[best];
        km[0] = ks[best];
        km[1] = best;
    }
done:
    free(cf);
    free(v);
    free(kk);
    free(okind);
    free(opar);
    return rc;
}
