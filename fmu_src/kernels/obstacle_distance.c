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
#include <math.h>

#define OD_SPHERE 0
#define OD_RECT 1
#define OD_BOX 2
/* doubles per obstacle in `par`: sphere c[3] radius; rectangle c[3] u[3] v[3] n[3] ha hb; box c[3] h[3] */
#define OD_PAR 14

/* np.maximum / np.minimum of two numbers */
static double vmax(double a, double b) { return a >= b ? a : b; }
static double vmin(double a, double b) { return a <= b ? a : b; }

/* norm3: sqrt((x^2 + y^2) + z^2) */
static double norm3(double x, double y, double z) { return sqrt(x * x + y * y + z * z); }

/* Sphere / Rectangle / Box .signed_distance of one point */
static double sd(int kind, const double *p, double X, double Y, double Z) {
    if (kind == OD_SPHERE)
        return norm3(X - p[0], Y - p[1], Z - p[2]) - p[3];
    if (kind == OD_RECT) {
        double dx = X - p[0], dy = Y - p[1], dz = Z - p[2];
        double a = vmin(vmax(dx * p[3] + dy * p[4] + dz * p[5], -p[12]), p[12]);
        double b = vmin(vmax(dx * p[6] + dy * p[7] + dz * p[8], -p[13]), p[13]);
        return norm3(X - (p[0] + a * p[3] + b * p[6]), Y - (p[1] + a * p[4] + b * p[7]),
                     Z - (p[2] + a * p[5] + b * p[8]));
    }
    double dx = fabs(X - p[0]) - p[3], dy = fabs(Y - p[1]) - p[4], dz = fabs(Z - p[2]) - p[5];
    double outside = norm3(vmax(dx, 0.0), vmax(dy, 0.0), vmax(dz, 0.0));
    double inside = vmin(vmax(vmax(dx, dy), dz), 0.0);
    return outside + inside;
}

/* out[j * n + k] = signed distance of point k to obstacle j, minus `sub`. */
int softarm_signed_distances(long M, const int *kind, const double *par, long n, const double *pts, double sub,
                             double *out) {
    for (long j = 0; j < M; ++j) {
        const double *p = par + j * OD_PAR;
        double *o = out + j * n;
        for (long k = 0; k < n; ++k)
            o[k] = sd(kind[j], p, pts[3 * k], pts[3 * k + 1], pts[3 * k + 2]) - sub;
    }
    return 0;
}

/* The obstacle's frame of segment_candidates: centre, axes (rows), half sizes, solid. */
typedef struct {
    double c[3], ax[3][3], h[3];
    int solid;
} frame;

static frame frame_of(int kind, const double *p) {
    frame f = {{p[0], p[1], p[2]}, {{1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, {0.0, 0.0, 1.0}}, {0.0, 0.0, 0.0}, 0};
    if (kind == OD_RECT) {
        for (int i = 0; i < 3; ++i) {
            f.ax[0][i] = p[3 + i];
            f.ax[1][i] = p[6 + i];
            f.ax[2][i] = p[9 + i];
        }
        f.h[0] = p[12];
        f.h[1] = p[13];
    } else if (kind == OD_BOX) {
        f.h[0] = p[3];
        f.h[1] = p[4];
        f.h[2] = p[5];
        f.solid = 1;
    }
    return f;
}

/* the clipped candidate of segment_candidates: a non-finite value is 0, then into [0, 1] */
static double clip01(double t) { return isfinite(t) ? vmin(vmax(t, 0.0), 1.0) : 0.0; }

static double at(int kind, const double *p, const double *a, const double *d, double t, double best) {
    double v = sd(kind, p, a[0] + t * d[0], a[1] + t * d[1], a[2] + t * d[2]);
    return v < best ? v : best;
}

/* Obstacle.segment_distance of the segment a -> b: the smallest signed distance at the
 * candidates of segment_candidates (t = 0, 1, the face breakpoints, the vertices of the 26
 * outside states, for a solid the kinks of max_i(|x_i| - h_i)). */
static double segment_distance(int kind, const double *p, const frame *f, const double *a, const double *b) {
    double d[3] = {b[0] - a[0], b[1] - a[1], b[2] - a[2]};
    double al[3], dl[3];
    for (int r = 0; r < 3; ++r) {
        al[r] = (a[0] - f->c[0]) * f->ax[r][0] + (a[1] - f->c[1]) * f->ax[r][1] + (a[2] - f->c[2]) * f->ax[r][2];
        dl[r] = d[0] * f->ax[r][0] + d[1] * f->ax[r][1] + d[2] * f->ax[r][2];
    }
    double best = at(kind, p, a, d, 0.0, INFINITY);
    best = at(kind, p, a, d, 1.0, best);
    for (int r = 0; r < 3; ++r)
        best = at(kind, p, a, d, clip01((f->h[r] - al[r]) / dl[r]), best);
    for (int r = 0; r < 3; ++r)
        best = at(kind, p, a, d, clip01((-f->h[r] - al[r]) / dl[r]), best);
    for (int si = -1; si <= 1; ++si)
        for (int sj = -1; sj <= 1; ++sj)
            for (int sk = -1; sk <= 1; ++sk) {
                if (si == 0 && sj == 0 && sk == 0)
                    continue;
                const double sig[3] = {si, sj, sk};
                double num = 0.0, den = 0.0;
                for (int r = 0; r < 3; ++r) {
                    double act = fabs(sig[r]);
                    double tr = al[r] * dl[r] * act - dl[r] * (sig[r] * f->h[r]);
                    double ur = dl[r] * dl[r] * act;
                    num = r == 0 ? tr : num + tr;
                    den = r == 0 ? ur : den + ur;
                }
                best = at(kind, p, a, d, clip01(-(num / den)), best);
            }
    if (f->solid) {
        static const int pairs[3][2] = {{0, 1}, {0, 2}, {1, 2}};
        static const double signs[4][2] = {{-1.0, -1.0}, {-1.0, 1.0}, {1.0, -1.0}, {1.0, 1.0}};
        for (int r = 0; r < 3; ++r)
            best = at(kind, p, a, d, clip01(-al[r] / dl[r]), best);
        for (int g = 0; g < 4; ++g)
            for (int q = 0; q < 3; ++q) {
                int i = pairs[q][0], j = pairs[q][1];
                double si = signs[g][0], sj = signs[g][1];
                double num = f->h[i] - f->h[j] - si * al[i] + sj * al[j];
                double den = si * dl[i] - sj * dl[j];
                best = at(kind, p, a, d, clip01(num / den), best);
            }
    }
    return best;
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
        for (long i = 0; i < m; ++i) {
            const double *a = x + 3 * i, *b = a + 3;
            double ex = b[0] - a[0], ey = b[1] - a[1], ez = b[2] - a[2];
            double length = sqrt(ex * ex + ey * ey + ez * ez);
            double lower = 0.5 * (dj[i] + dj[i + 1] - length) - slack;
            tj[i] = 0;
            if (lower <= dmin + slack || lower <= touch_m + slack) {
                double s = segment_distance(kind[j], p, &f, a, b);
                tj[i] = s <= touch_m;
                best = s < best ? s : best;
                if (count++ == 0)
                    first = i;
            }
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
