/* obstacle_geometry.h -- the numpy obstacle geometry of softarm_fmu/world/obstacles.py, repeated in C.
 *
 * Shared by the compiled kernels (obstacle_distance.c, env_sampler.c, tube_closest.c): the signed
 * distance of a point to a Sphere, a Rectangle or a Box (their .signed_distance), the offset from
 * its closest point, and the exact distance of a segment to one (Obstacle.segment_distance over
 * segment_candidates), operation for operation
 * in numpy's order, so every value is numpy's bit for bit (compiled without fused
 * multiply-add; np.maximum/np.minimum as `a >= b ? a : b` and `a <= b ? a : b`, their values
 * on numbers).  Static inline functions only: no state.
 */
#ifndef SOFTARM_OBSTACLE_GEOMETRY_H
#define SOFTARM_OBSTACLE_GEOMETRY_H
#include <math.h>

#define OD_SPHERE 0
#define OD_RECT 1
#define OD_BOX 2
/* doubles per obstacle in `par`: sphere c[3] radius; rectangle c[3] u[3] v[3] n[3] ha hb; box c[3] h[3] */
#define OD_PAR 14

/* np.maximum / np.minimum of two numbers */
static inline double vmax(double a, double b) { return a >= b ? a : b; }
static inline double vmin(double a, double b) { return a <= b ? a : b; }

/* norm3: sqrt((x^2 + y^2) + z^2) */
static inline double norm3(double x, double y, double z) { return sqrt(x * x + y * y + z * z); }

/* Sphere / Rectangle / Box .signed_distance of one point */
static inline double sd(int kind, const double *p, double X, double Y, double Z) {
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

/* The offset of (X, Y, Z) from the obstacle's closest point, into e (a sphere's: from its centre):
 * a rectangle's from the point of the plate its in-plane coordinates clamp to, a box's per axis by
 * the sign of the offset from the centre (0 at 0, np.sign) times its excess over the half size.
 * Its norm is the distance outside the obstacle, its direction the distance's gradient there (the
 * tube kernel's end proof, the path segments' convexity bound).  A NaN stays a NaN. */
static inline void closest_offset(int kind, const double *p, double X, double Y, double Z, double e[3]) {
    double dx = X - p[0], dy = Y - p[1], dz = Z - p[2];
    if (kind == OD_SPHERE) {
        e[0] = dx;
        e[1] = dy;
        e[2] = dz;
    } else if (kind == OD_RECT) {
        double a = dx * p[3] + dy * p[4] + dz * p[5], b = dx * p[6] + dy * p[7] + dz * p[8];
        a = a < -p[12] ? -p[12] : (a > p[12] ? p[12] : a);
        b = b < -p[13] ? -p[13] : (b > p[13] ? p[13] : b);
        e[0] = dx - a * p[3] - b * p[6];
        e[1] = dy - a * p[4] - b * p[7];
        e[2] = dz - a * p[5] - b * p[8];
    } else {
        const double d[3] = {dx, dy, dz};
        for (int i = 0; i < 3; ++i) {
            double w = fabs(d[i]) - p[3 + i];
            e[i] = (d[i] > 0.0 ? 1.0 : (d[i] < 0.0 ? -1.0 : 0.0)) * (w < 0.0 ? 0.0 : w);
        }
    }
}

/* The obstacle's frame of segment_candidates: centre, axes (rows), half sizes, solid. */
typedef struct {
    double c[3], ax[3][3], h[3];
    int solid;
} frame;

static inline frame frame_of(int kind, const double *p) {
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
static inline double clip01(double t) { return isfinite(t) ? vmin(vmax(t, 0.0), 1.0) : 0.0; }

static inline double at(int kind, const double *p, const double *a, const double *d, double t, double best) {
    double v = sd(kind, p, a[0] + t * d[0], a[1] + t * d[1], a[2] + t * d[2]);
    return v < best ? v : best;
}

/* Obstacle.segment_distance of the segment a -> b: the smallest signed distance at the
 * candidates of segment_candidates (t = 0, 1, the face breakpoints, the vertices of the 26
 * outside states, for a solid the kinks of max_i(|x_i| - h_i)). */
static inline double segment_distance(int kind, const double *p, const frame *f, const double *a, const double *b) {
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

#endif
