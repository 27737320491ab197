/* trajectory_metrics.c -- the per-sample metrics of a recording in one pass, compiled.
 *
 * The kernel of softarm_fmu.evaluation.metrics_kernel: what compute_metrics
 * (softarm_fmu/evaluation/metrics.py) derives from the recorded tip path, actuator states and
 * set-points, length and curvature besides the clearances -- the tip's steps and speeds, the
 * stall intervals (stall_intervals), each goal's closest approach, the saturation counts
 * (saturation_time), the samples with a state on a limit, the length range, the largest
 * speed and curvature, and the squared third differences of jerk_integral.  Each value is
 * computed by the operations numpy performs on that number, in the same order (compiled
 * without fused multiply-add), so it is numpy's bit for bit; the sums over a whole array
 * (path length, jerk) are left to numpy, which sums these same arrays.
 *
 * C99, no global mutable state, no allocation.
 */
#include <math.h>

/* the finite-ness the kernel requires: anything else is left to numpy (NaN ordering) */
static int all_finite(const double *a, long n) {
    for (long i = 0; i < n; ++i)
        if (!isfinite(a[i]))
            return 0;
    return 1;
}

static double norm3(double x, double y, double z) { return sqrt(x * x + y * y + z * z); }

/* Layout of `out` (doubles): [0] length min, [1] length max, [2] max speed, [3] max kappa.
 * Layout of `counts` (longs): [0] stall edges written, [1] rows with a sent set-point outside,
 * [2] samples k < n - 1 with a state on a limit, [3 .. 3 + A) per actuator set-points outside.
 *
 * n samples >= 1 of the tip x (n, 3) [m], step dt [s], dt3 = dt ** 3 (as Python computes it);
 * G goals (G, 3) and the current goal gi (n,) of each sample; r_gl and v_min of the stall
 * rule; A actuators: states q (n, A), set-points q_cmd (n, A) (NaN rows: not sent), their
 * ranges q_min, q_max and the tolerance atol of a state on a limit; length and kappa (n,).
 *
 * Writes steps (n - 1): |x[k+1] - x[k]|; jerk_sq (n - 3, 3): the squared third differences /
 * dt3; edges: the stall intervals' first and one-past-last sample indices, alternately (at
 * most n); goal_min (G): the smallest tip distance to each goal.
 * Returns 0, or 1 where an input it needs finite is not (nothing is then to be trusted). */
int softarm_trajectory_metrics(long n, const double *x, double dt, double dt3, long G, const double *goals,
                               const long long *gi, double r_gl, double v_min, long A, const double *q,
                               const double *q_cmd, const double *q_min, const double *q_max, const double *atol,
                               const double *length, const double *kappa, double *steps, double *jerk_sq,
                               long *edges, double *goal_min, double *out, long *counts) {
    if (n < 1 || !all_finite(x, 3 * n) || !all_finite(q, A * n) || !all_finite(length, n) || !all_finite(kappa, n))
        return 1;
    double max_speed = 0.0;
    for (long k = 0; k + 1 < n; ++k) {
        const double *a = x + 3 * k;
        steps[k] = norm3(a[3] - a[0], a[4] - a[1], a[5] - a[2]);
        double v = steps[k] / dt;
        if (k == 0 || v > max_speed)
            max_speed = v;
    }
    /* stalls: slow, far from the current goal, a goal still current; runs of consecutive flags */
    long n_edges = 0;
    int prev = 0;
    if (G > 0) {
        for (long k = 0; k + 1 < n; ++k) {
            long long g = gi[k];
            int active = g >= 0 && g < G;
            long long c = G == 1 ? 0 : (g < 0 ? 0 : (g > G - 1 ? G - 1 : g));
            const double *p = goals + 3 * c, *a = x + 3 * k;
            int far = norm3(a[0] - p[0], a[1] - p[1], a[2] - p[2]) > r_gl;
            int flag = (steps[k] / dt < v_min) && far && active;
            if (flag != prev)
                edges[n_edges++] = k;
            prev = flag;
        }
        if (prev)
            edges[n_edges++] = n - 1;
    }
    for (long j = 0; j < G; ++j) {
        const double *p = goals + 3 * j;
        double best = INFINITY;
        for (long k = 0; k < n; ++k) {
            const double *a = x + 3 * k;
            double d = norm3(a[0] - p[0], a[1] - p[1], a[2] - p[2]);
            best = d < best ? d : best;
        }
        goal_min[j] = best;
    }
    /* set-points outside their range (rows with a non-finite entry were not sent) */
    long sat_rows = 0;
    for (long i = 0; i < A; ++i)
        counts[3 + i] = 0;
    for (long k = 0; k < n; ++k) {
        const double *u = q_cmd + A * k;
        if (!all_finite(u, A))
            continue;
        int any = 0;
        for (long i = 0; i < A; ++i)
            if (u[i] < q_min[i] || u[i] > q_max[i]) {
                any = 1;
                counts[3 + i] += 1;
            }
        sat_rows += any;
    }
    long at_limit = 0;
    for (long k = 0; k + 1 < n; ++k) {
        const double *s = q + A * k;
        for (long i = 0; i < A; ++i)
            if (fabs(s[i] - q_min[i]) <= atol[i] || fabs(s[i] - q_max[i]) <= atol[i] || s[i] == q_min[i] ||
                s[i] == q_max[i]) {
                at_limit += 1;
                break;
            }
    }
    for (long k = 0; k + 3 < n; ++k)
        for (int c = 0; c < 3; ++c) {
            double d3 = (x[3 * (k + 3) + c] - 3.0 * x[3 * (k + 2) + c] + 3.0 * x[3 * (k + 1) + c] - x[3 * k + c]) / dt3;
            jerk_sq[3 * k + c] = d3 * d3;
        }
    double lmin = length[0], lmax = length[0], kmax = kappa[0];
    for (long k = 1; k < n; ++k) {
        lmin = length[k] < lmin ? length[k] : lmin;
        lmax = length[k] > lmax ? length[k] : lmax;
        kmax = kappa[k] > kmax ? kappa[k] : kmax;
    }
    out[0] = lmin;
    out[1] = lmax;
    out[2] = max_speed;
    out[3] = kmax;
    counts[0] = n_edges;
    counts[1] = sat_rows;
    counts[2] = at_limit;
    return 0;
}
