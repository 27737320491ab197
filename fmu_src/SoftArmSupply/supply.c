/*
 * supply.c - closed-form step of the pneumatic supply (see supply.h).
 *
 * Relative to the clamped set-point r, with d = p_reg - r, e = p - r and
 * q = d - e = p_reg - p (proportional to the orifice flow), over a step with r
 * constant:
 *
 *   d(t) = d0 exp(-a t)                                    (a = 1/tau_reg)
 *   linear regime (|q| <= dp_lim):
 *     e(t) = e0 exp(-k t) + k d0 phi(t),  phi = (exp(-a t) - exp(-k t)) / (k - a)
 *   flow limit, sigma = +1 filling / -1 venting (sigma q >= dp_lim):
 *     e(t) = e0 + sigma s t
 *
 * phi is evaluated without cancellation (expm1) and is continuous at a = k.
 * In each regime dq/dt is a sum of two exponentials (linear) or an exponential
 * plus a constant (limit), so it has at most one zero: q has at most one
 * extremum, found by bisection on dq/dt, and is monotone on either side of it.
 * The first time q leaves the regime's band is then found by bisection on each
 * monotone piece (to a few ulps of the step); the state there starts the next
 * segment.  The vector field is continuous (s = k dp_lim, so dq/dt is the same
 * on both sides of a switch): the next regime is decided by the direction of
 * dq/dt.  A step of any length gives the exact solution (to rounding); at most
 * SUP_MAX_SEGMENTS segments per step (a step has at most three with r held).
 */
#include <math.h>

#include "supply.h"

#define SUP_MAX_SEGMENTS 16
#define SUP_BISECTIONS 200

void sup_prepare(sup_config *c)
{
    c->a = c->tau_reg > 0 ? 1.0 / c->tau_reg : 0.0;
    c->k = c->R * c->T * c->G / c->V;
    c->s = c->R * c->T * c->m_dot_max / c->V;
    c->dp_lim = c->m_dot_max / c->G;
}

void sup_reset(const sup_config *c, sup_state *s, double p_start)
{
    (void)c;
    s->p_reg = s->p = p_start;
    s->m_dot = 0.0;
    s->t_flow_limited = s->t_supply_limited = 0.0;
    s->valve = 0;
    s->saturated = 0;
    s->segments = 0;
}

double sup_flow(const sup_config *c, double p_reg, double p)
{
    double m = c->G * (p_reg - p);
    if (m > c->m_dot_max)
        return c->m_dot_max;
    if (m < -c->m_dot_max)
        return -c->m_dot_max;
    return m;
}

/* (1 - exp(-y)) / y for y >= 0, 1 at y = 0 */
static double g1(double y)
{
    if (y < 1e-8)
        return 1.0 - 0.5 * y;
    return -expm1(-y) / y;
}

/* (exp(-a t) - exp(-k t)) / (k - a), a, k >= 0, without cancellation */
static double phi(double a, double k, double t)
{
    double m = a < k ? a : k;
    return exp(-m * t) * t * g1(fabs(k - a) * t);
}

typedef struct {
    double a, k, s, lim;
    double d0, e0;
    int sigma; /* regime: -1, 0, +1 */
} segment;

static void eval(const segment *g, double t, double *d, double *e)
{
    *d = g->d0 * exp(-g->a * t);
    if (g->sigma == 0)
        *e = g->e0 * exp(-g->k * t) + g->k * g->d0 * phi(g->a, g->k, t);
    else
        *e = g->e0 + g->sigma * g->s * t;
}

static double q_at(const segment *g, double t)
{
    double d, e;
    eval(g, t, &d, &e);
    return d - e;
}

/* dq/dt at t */
static double dq_at(const segment *g, double t)
{
    double d, e;
    eval(g, t, &d, &e);
    if (g->sigma == 0)
        return -g->a * d - g->k * (d - e);
    return -g->a * d - g->sigma * g->s;
}

/* > 0 outside the segment's band: linear |q| > lim (boundary b = +-1 chosen by the caller),
 * limit sigma q < lim */
static double outside(const segment *g, int b, double t)
{
    double q = q_at(g, t);
    return g->sigma == 0 ? b * q - g->lim : g->lim - g->sigma * q;
}

/* Root of a function increasing through 0 on [lo, hi] (f(lo) <= 0 < f(hi)): the first point
 * known to be at or beyond the root. */
static double bisect_exit(const segment *g, int b, double lo, double hi)
{
    int i;
    for (i = 0; i < SUP_BISECTIONS && hi - lo > 4.0 * 2.220446049250313e-16 * hi; ++i) {
        double mid = 0.5 * (lo + hi);
        if (outside(g, b, mid) > 0)
            hi = mid;
        else
            lo = mid;
    }
    return hi;
}

/* Zero of dq/dt in (0, T) if it changes sign there, else -1. */
static double extremum(const segment *g, double T)
{
    double lo = 0.0, hi = T, f0 = dq_at(g, 0.0), f1 = dq_at(g, T);
    int i;
    if (!(f0 * f1 < 0))
        return -1.0;
    for (i = 0; i < SUP_BISECTIONS && hi - lo > 4.0 * 2.220446049250313e-16 * hi; ++i) {
        double mid = 0.5 * (lo + hi), fm = dq_at(g, mid);
        if ((fm < 0) == (f0 < 0))
            lo = mid;
        else
            hi = mid;
    }
    return 0.5 * (lo + hi);
}

/* First time in (0, T] at which the segment leaves its regime, or -1; *to = the next regime. */
static double exit_time(const segment *g, double T, int *to)
{
    double cuts[3];
    int n = 0, i, b;
    double te = extremum(g, T);
    cuts[n++] = 0.0;
    if (te > 0 && te < T)
        cuts[n++] = te;
    cuts[n++] = T;
    for (i = 0; i + 1 < n; ++i) {
        double lo = cuts[i], hi = cuts[i + 1];
        if (g->sigma != 0) {
            if (outside(g, 0, hi) > 0 && !(outside(g, 0, lo) > 0)) {
                *to = 0;
                return bisect_exit(g, 0, lo, hi);
            }
            continue;
        }
        for (b = -1; b <= 1; b += 2)
            if (outside(g, b, hi) > 0 && !(outside(g, b, lo) > 0)) {
                *to = b;
                return bisect_exit(g, b, lo, hi);
            }
    }
    return -1.0;
}

/* Regime at q (on a boundary: the limit if the flow is growing out of the band). */
static int regime(const sup_config *c, double d, double q)
{
    int sg = q > 0 ? 1 : -1;
    if (fabs(q) < c->dp_lim)
        return 0;
    if (fabs(q) > c->dp_lim)
        return sg;
    return sg * (-c->a * d) - c->s > 0 ? sg : 0;
}

void sup_step(const sup_config *c, sup_state *st, double p_set, double h)
{
    double r = p_set, t = 0.0, d, e;
    int clamped = 0, limited = 0, sigma, n = 0;
    segment g;
    if (r > c->p_supply) {
        r = c->p_supply;
        clamped = 1;
    } else if (r < c->p_atm) {
        r = c->p_atm;
        clamped = 1;
    }
    if (c->tau_reg <= 0)
        st->p_reg = r; /* ideal regulator */
    d = st->p_reg - r;
    e = st->p - r;
    sigma = regime(c, d, d - e);
    g.a = c->a;
    g.k = c->k;
    g.s = c->s;
    g.lim = c->dp_lim;
    while (t < h) {
        double T = h - t, tau;
        int to = sigma;
        g.d0 = d;
        g.e0 = e;
        g.sigma = sigma;
        ++n;
        tau = n < SUP_MAX_SEGMENTS ? exit_time(&g, T, &to) : -1.0;
        if (!(tau > 0) || tau >= T)
            tau = T;
        eval(&g, tau, &d, &e);
        if (sigma != 0) {
            limited = 1;
            st->t_flow_limited += tau;
        }
        t = tau >= T ? h : t + tau;
        if (tau < T)
            sigma = to;
    }
    st->p_reg = r + d;
    st->p = r + e;
    st->m_dot = sup_flow(c, st->p_reg, st->p);
    st->valve = sigma;
    if (clamped)
        st->t_supply_limited += h;
    st->saturated = clamped || limited;
    st->segments = n;
}
