/* obstacle_distance.c -- signed distances of a recording to spheres, rectangles and boxes, compiled.
 *
 * The kernel of softarm_fmu.world.distance_kernel: the per-sample distances of a run's tip and
 * backbone to each obstacle (softarm_fmu.evaluation.metrics.obstacle_clearances) and the exact
 * closest approach of the tip's straight path between samples
 * (softarm_fmu.studies.bench.path_segment_distance).  It repeats the numpy code of
 * softarm_fmu/world/obstacles.py operation for operation -- Sphere, Rectangle and Box
 * .signed_distance, segment_candidates and Obstacle.segment_distance, the 1-Lipschitz bounds
 * of path_segment_distance -- in the same order, so every value is the value numpy computes,
 * bit for bit (compiled without fused multiply-add; np.maximum/np.minimum as `a >= b ? a : b`
 * and `a <= b ? a : b`, their values on numbers).
 *
 * C99, no global mutable state, no allocation.
 */
#include "obstacle_geometry.h"

/* out[j * n + k] = signed distance of point k to obstacle j, minus `sub`. */
int softarm_signed_distances(long M, const int *kind, const double *par, long n, const double *pts, double sub,
                             double *out) {
    for (long j = 0; j < M; ++j) {
        const double *p = par + j * OD_PAR;
        double *o = out + j * n;
        switch (kind[j]) { /* one loop per kind: the compiler can keep the obstacle in registers */
        case OD_SPHERE:
            for (long k = 0; k < n; ++k) o[k] = sd(OD_SPHERE, p, pts[3 * k], pts[3 * k + 1], pts[3 * k + 2]) - sub;
            break;
        case OD_RECT:
            for (long k = 0; k < n; ++k) o[k] = sd(OD_RECT, p, pts[3 * k], pts[3 * k + 1], pts[3 * k + 2]) - sub;
            break;
        default:
            for (long k = 0; k < n; ++k) o[k] = sd(OD_BOX, p, pts[3 * k], pts[3 * k + 1], pts[3 * k + 2]) - sub;
        }
    }
    return 0;
}

/* out[r] = the smallest of the len >= 1 numbers a[r len .. r len + len - 1], for each of `rows`
 * rows: numpy's a.min(axis=-1), whose reduction over a short last axis costs a few microseconds
 * per hundred rows.  Returns 1 if a row holds a NaN or its smallest is a zero (numpy's order of
 * reduction decides the sign of a zero; the caller lets numpy compute those), else 0. */
int softarm_row_min(long rows, long len, const double *a, double *out) {
    int other = 0;
    for (long r = 0; r < rows; ++r) {
        const double *x = a + r * len;
        double m = x[0];
        for (long j = 0; j < len; ++j) {
            other |= x[j] != x[j]; /* a NaN */
            m = x[j] < m ? x[j] : m;
        }
        other |= m == 0.0;
        out[r] = m;
    }
    return other;
}

/* The unit vector from the obstacle's closest point to (X, Y, Z) (a sphere's: from its centre), the
 * gradient of its distance there, into g; 0 where the point is not at least `far` outside it, 1e-4
 * times 1 + the coordinates' size (then the gradient is not used).  Rounding moves it by about
 * 1e-16 (1 + |coordinates|) / distance, so by at most about 1e-12. */
static int outward(int kind, const double *p, double X, double Y, double Z, double g[3]) {
    double far = 1e-4 * (1.0 + fabs(X) + fabs(Y) + fabs(Z) + fabs(p[0]) + fabs(p[1]) + fabs(p[2]));
    double e[3];
    closest_offset(kind, p, X, Y, Z, e);
    double n = norm3(e[0], e[1], e[2]);
    if (!((kind == OD_SPHERE ? n - p[3] : n) >= far) || !isfinite(n))
        return 0;
    g[0] = e[0] / n;
    g[1] = e[1] / n;
    g[2] = e[2] / n;
    return 1;
}

/* A lower bound of the obstacle's distance over the segment a -> b (length `length`, distances da
 * and db at its ends) from the convexity of the distance to a convex set (a sphere, a plate, a
 * box): the distance is above its tangent lines at both ends, so above the smaller of their upper
 * envelope's values at the ends and at their crossing.  -inf where a tangent is not known (an end
 * near the obstacle or inside it, see outward) or the segment is longer than 1 cm: the slopes' rounding
 * then moves the bound by at most about 1e-14 m, far below the caller's slack. */
static double convex_bound(int kind, const double *p, const double *a, const double *b, double da, double db,
                           double length) {
    double ga[3], gb[3];
    if (!(length > 0.0 && length <= 1e-2) || !outward(kind, p, a[0], a[1], a[2], ga) ||
        !outward(kind, p, b[0], b[1], b[2], gb))
        return -INFINITY;
    double u[3] = {(b[0] - a[0]) / length, (b[1] - a[1]) / length, (b[2] - a[2]) / length};
    double s0 = ga[0] * u[0] + ga[1] * u[1] + ga[2] * u[2]; /* slopes along the segment at its ends */
    double s1 = gb[0] * u[0] + gb[1] * u[1] + gb[2] * u[2];
    double at0 = vmax(da, db - s1 * length), at1 = vmax(da + s0 * length, db);
    double lower = vmin(at0, at1);
    if (s0 < s1) { /* the lines cross inside when the distance falls at a and rises at b */
        double t = (db - da - s1 * length) / (s0 - s1);
        if (t > 0.0 && t < length)
            lower = vmin(lower, da + s0 * t);
    }
    return lower;
}

/* path_segment_distance for each obstacle j of the n >= 2 path samples x (n, 3), given their
 * signed distances d_x (M, n): seg_min[j], the smallest distance over the segments
 * x[i] -> x[i+1], and touch[j * (n - 1) + i], segment i's distance <= touch_m.  Past two
 * segments only those whose 1-Lipschitz bound (d_i + d_i+1 - |x_i+1 - x_i|) / 2 - slack reaches
 * the smallest sample distance or touch_m (+ slack) are computed (at least two); the others
 * are neither.  Returns 0, or -1 for n < 2. */
int softarm_path_segments(long n, const double *x, long M, const int *kind, const double *par, const double *d_x,
                          double touch_m, double slack, double *seg_min, unsigned char *touch) {
    if (n < 2)
        return -1;
    long m = n - 1;
    for (long j = 0; j < M; ++j) {
        const double *p = par + j * OD_PAR;
        const double *dj = d_x + j * n;
        unsigned char *tj = touch + j * m;
        frame f = frame_of(kind[j], p);
        double best = INFINITY;
        if (m <= 2) {
            for (long i = 0; i < m; ++i) {
                double s = segment_distance(kind[j], p, &f, x + 3 * i, x + 3 * (i + 1));
                tj[i] = s <= touch_m;
                best = s < best ? s : best;
            }
            seg_min[j] = best;
            continue;
        }
        double dmin = dj[0];
        for (long i = 1; i < n; ++i)
            dmin = dj[i] < dmin ? dj[i] : dmin;
        long count = 0, first = -1;
        /* the bounds first, in a loop without calls (it vectorises), marking the candidates in tj */
        for (long i = 0; i < m; ++i) {
            const double *a = x + 3 * i, *b = a + 3;
            double ex = b[0] - a[0], ey = b[1] - a[1], ez = b[2] - a[2];
            double length = sqrt(ex * ex + ey * ey + ez * ez);
            double lower = 0.5 * (dj[i] + dj[i + 1] - length) - slack;
            tj[i] = (lower <= dmin + slack) | (lower <= touch_m + slack);
        }
        for (long i = 0; i < m; ++i) {
            if (!tj[i])
                continue;
            /* convexity excludes most of the segments the Lipschitz bound lets through (those about
             * the closest sample, the path approaching and leaving it): their exact distance is
             * the costly part */
            const double *a = x + 3 * i, *b = a + 3;
            double ex = b[0] - a[0], ey = b[1] - a[1], ez = b[2] - a[2];
            double lower = convex_bound(kind[j], p, a, b, dj[i], dj[i + 1], sqrt(ex * ex + ey * ey + ez * ez)) - slack;
            if (!(lower <= dmin + slack || lower <= touch_m + slack)) {
                tj[i] = 0;
                continue;
            }
            double s = segment_distance(kind[j], p, &f, x + 3 * i, x + 3 * (i + 1));
            tj[i] = s <= touch_m;
            best = s < best ? s : best;
            if (count++ == 0)
                first = i;
        }
        if (count < 2) { /* at least two: none -> 0 and 1; one -> it and its neighbour */
            long extra[2] = {0, 1};
            int k_extra = count == 0 ? 2 : 1;
            if (count == 1)
                extra[0] = first == 0 ? 1 : first - 1;
            for (int e = 0; e < k_extra; ++e) {
                long i = extra[e];
                double s = segment_distance(kind[j], p, &f, x + 3 * i, x + 3 * (i + 1));
                tj[i] = s <= touch_m;
                best = s < best ? s : best;
            }
        }
        seg_min[j] = best;
    }
    return 0;
}

/* A recording's distances to M obstacles in one call: the tip's n samples x (n, 3) into
 * d_tip[j * n + k] and the backbone's n K points body (n, K, 3), minus r, into
 * d_body[(j * n + k) * K + i] (softarm_signed_distances of both); each sample's closest backbone
 * point per obstacle, body_ps[j * n + k] (softarm_row_min), and over all obstacles tip_min[k] and
 * body_min[k]: numpy's np.min(d_tip, axis=0) and the row minima of np.min(d_body, axis=0), whose
 * values do not depend on the order of the minima unless a NaN or a zero is among them.  Returns 1
 * if one is, or a coordinate is not finite (nothing is then computed: the caller lets numpy
 * compute), else 0. */
int softarm_recording_distances(long M, const int *kind, const double *par, long n, const double *x, long K,
                                const double *body, double r, double *d_tip, double *d_body, double *body_ps,
                                double *tip_min, double *body_min) {
    int finite = 1;
    for (long i = 0; i < 3 * n; ++i)
        finite &= isfinite(x[i]) != 0;
    for (long i = 0; i < 3 * n * K; ++i)
        finite &= isfinite(body[i]) != 0;
    if (!finite)
        return 1;
    softarm_signed_distances(M, kind, par, n, x, 0.0, d_tip);
    softarm_signed_distances(M, kind, par, n * K, body, r, d_body);
    int other = softarm_row_min(M * n, K, d_body, body_ps);
    for (long k = 0; k < n; ++k) {
        tip_min[k] = d_tip[k];
        body_min[k] = body_ps[k];
    }
    for (long j = 1; j < M; ++j) {
        const double *t = d_tip + j * n, *b = body_ps + j * n;
        for (long k = 0; k < n; ++k) {
            tip_min[k] = t[k] < tip_min[k] ? t[k] : tip_min[k];
            body_min[k] = b[k] < body_min[k] ? b[k] : body_min[k];
        }
    }
    for (long j = 0; j < M * n; ++j)
        other |= d_tip[j] != d_tip[j];
    for (long k = 0; k < n; ++k)
        other |= tip_min[k] == 0.0;
    return other;
}
