/*
 * body.c - whole-body avoidance: sensing of the backbone, the Jacobian at a
 * closest point, the far-field null-space correction and the safety layer
 * (docs/body_avoidance.md), transcribed from softarm_fmu/controller/body.py.
 *
 * Scalar code (the sensor, jacobian_at, limit_scale, the blocking rules) keeps
 * the Python operand order, calls the same libm functions and reproduces the
 * Python tie rules of min/max/round, so it is bit-identical.  numpy's matrix
 * products (OpenBLAS kernels, their own summation order), np.linalg.det /
 * solve (LAPACK LU) and np.linalg.svd are replaced by plain left-to-right sums,
 * a cofactor determinant, Gaussian elimination with partial pivoting and a
 * one-sided Jacobi SVD with the same rank rule (singular values below
 * RCOND_SAFE of the largest dropped): the same quantities to rounding.
 */
#include <math.h>
#include <string.h>

#include "body.h"

/* math.pi, body._GR, redundancy.EPS_M */
#define BODY_PI 3.141592653589793
#define BODY_GR 0.6180339887498949
#define BODY_EPS_M 1e-4
/* One-sided Jacobi: columns counted orthogonal below this cosine; sweeps at most. */
#define JACOBI_TOL 1e-15
#define JACOBI_SWEEPS 60

/* Python's x ** 2 for a float: libm pow (a volatile exponent keeps the compiler from turning it into x * x). */
static double pow2(double x)
{
    volatile double two = 2.0;
    return pow(x, two);
}

/* ---------------------------------------------------------------- sensing */

void body_arc_point(double bx, double by, double kappa, double phi, double s, double p[3])
{
    double th = kappa * s, t2 = th * th, g1, g2, a;
    if (fabs(th) < 1e-3) {
        g1 = 0.5 - t2 / 24.0 + t2 * t2 / 720.0;
        g2 = 1.0 - t2 / 6.0 + t2 * t2 / 120.0;
    } else {
        g1 = (1.0 - cos(th)) / t2;
        g2 = sin(th) / th;
    }
    a = kappa * s * s * g1;
    p[0] = bx + a * cos(phi);
    p[1] = by + a * sin(phi);
    p[2] = s * g2;
}

/* body._signed: signed distance of p and the vector into the material */
static double signed_dist(const nav_obstacle *o, const double p[3], double r[3])
{
    double c[3], d;
    int inside = nav_closest_point(o, p[0], p[1], p[2], c);
    r[0] = c[0] - p[0];
    r[1] = c[1] - p[1];
    r[2] = c[2] - p[2];
    d = sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2]);
    if (inside) {
        r[0] = -r[0];
        r[1] = -r[1];
        r[2] = -r[2];
        return -d;
    }
    return d;
}

static double signed_at(const nav_obstacle *o, double bx, double by, double kappa, double phi, double s)
{
    double p[3], r[3];
    body_arc_point(bx, by, kappa, phi, s, p);
    return signed_dist(o, p, r);
}

/* body._sphere_closest */
static double sphere_closest(const nav_obstacle *o, double bx, double by, double kappa, double phi, double l)
{
    double cx = o->c[0], cy = o->c[1], cz = o->c[2];
    double ex = cos(phi), ey = sin(phi);
    double wx = cx - bx, wy = cy - by;
    double xp = wx * ex + wy * ey, zp = cz, alpha, th_l, d0, d1, p[3];
    int i;
    if (kappa <= 1e-100 || kappa * l < 1e-12) {
        double m = 0.0 > zp ? 0.0 : zp; /* max(zp, 0.0) */
        return l < m ? l : m;           /* min(m, l) */
    }
    alpha = atan2(kappa * zp, 1.0 - kappa * xp);
    th_l = kappa * l;
    for (i = 0; i < 2; ++i) {
        double a = i == 0 ? alpha : alpha + 2.0 * BODY_PI;
        if (0.0 <= a && a <= th_l)
            return a / kappa;
    }
    d0 = pow2(bx - cx) + pow2(by - cy) + cz * cz;
    body_arc_point(bx, by, kappa, phi, l, p);
    d1 = pow2(p[0] - cx) + pow2(p[1] - cy) + pow2(p[2] - cz);
    return d0 <= d1 ? 0.0 : l;
}

/* body.closest_on_arc (the arc length only) */
static double closest_on_arc(const nav_obstacle *o, double bx, double by, double kappa, double phi, double l)
{
    const int n = BODY_N_COARSE;
    double f[BODY_N_COARSE], h, a, b, x1, x2, f1, f2, s, fs;
    int j, jm;
    if (o->kind == NAV_KIND_SPHERE)
        return sphere_closest(o, bx, by, kappa, phi, l);
    if (l <= 0.0)
        return 0.0;
    h = l / (double)(n - 1);
    for (j = 0; j < n; ++j)
        f[j] = signed_at(o, bx, by, kappa, phi, (double)j * h);
    jm = 0; /* min(range(n), key=f): the first minimal */
    for (j = 1; j < n; ++j)
        if (f[j] < f[jm])
            jm = j;
    a = (double)(jm - 1 > 0 ? jm - 1 : 0) * h;
    b = (double)(jm + 1 < n - 1 ? jm + 1 : n - 1) * h;
    x1 = b - BODY_GR * (b - a);
    x2 = a + BODY_GR * (b - a);
    f1 = signed_at(o, bx, by, kappa, phi, x1);
    f2 = signed_at(o, bx, by, kappa, phi, x2);
    while (b - a > BODY_GOLDEN_TOL) {
        if (f1 < f2) {
            b = x2;
            x2 = x1;
            f2 = f1;
            x1 = b - BODY_GR * (b - a);
            f1 = signed_at(o, bx, by, kappa, phi, x1);
        } else {
            a = x1;
            x1 = x2;
            f1 = f2;
            x2 = a + BODY_GR * (b - a);
            f2 = signed_at(o, bx, by, kappa, phi, x2);
        }
    }
    if (f1 < f2) {
        s = x1;
        fs = f1;
    } else {
        s = x2;
        fs = f2;
    }
    if (f[jm] < fs)
        s = (double)jm * h;
    return s;
}

int body_sense(const nav_config *cfg, double bx, double by, double kappa, double phi, double l,
               body_reading out[NAV_MAX_OBSTACLES])
{
    double m[3], half = 0.5 * l;
    int i, n = 0;
    body_arc_point(bx, by, kappa, phi, 0.5 * l, m);
    for (i = 0; i < cfg->n_obstacles; ++i) {
        const nav_obstacle *o = &cfg->obs[i];
        double dx = o->c[0] - m[0], dy = o->c[1] - m[1], dz = o->c[2] - m[2];
        double lim = o->reach + half, s, p[3], r[3], d;
        if (dx * dx + dy * dy + dz * dz >= lim * lim)
            continue;
        if (o->kind != NAV_KIND_SPHERE) {
            double q[3], ex, ey, ez, far;
            int inside = nav_closest_point(o, m[0], m[1], m[2], q);
            ex = q[0] - m[0];
            ey = q[1] - m[1];
            ez = q[2] - m[2];
            far = cfg->r_l + half;
            if (!inside && ex * ex + ey * ey + ez * ez >= far * far)
                continue;
        }
        s = closest_on_arc(o, bx, by, kappa, phi, l);
        body_arc_point(bx, by, kappa, phi, s, p);
        d = signed_dist(o, p, r);
        if (fabs(d) < cfg->r_l) {
            body_reading *b = &out[n++];
            b->index = i;
            b->s = s;
            memcpy(b->point, p, sizeof p);
            memcpy(b->r_o, r, sizeof r);
            b->inside = d < 0.0;
            b->distance = sqrt(pow2(r[0]) + pow2(r[1]) + pow2(r[2]));
        }
    }
    /* out.sort(key=distance): stable insertion sort */
    for (i = 1; i < n; ++i) {
        body_reading x = out[i];
        int j = i;
        while (j > 0 && x.distance < out[j - 1].distance) {
            out[j] = out[j - 1];
            --j;
        }
        out[j] = x;
    }
    return n;
}

/* ---------------------------------------------------------------- Jacobian at sigma */

void body_jacobian_at(const double *Jb, int n, double sigma, double Ji[18])
{
    double x = sigma * (double)(n - 1), fl, fr, t, w_m, w_0, w_p;
    int k, j;
    if (n == 2) {
        for (j = 0; j < 18; ++j)
            Ji[j] = (1.0 - x) * Jb[j] + x * Jb[18 + j];
        return;
    }
    fl = floor(x); /* int(round(x)): round half to even */
    fr = x - fl;
    k = (int)fl;
    if (fr > 0.5 || (fr == 0.5 && k % 2 != 0))
        k += 1;
    if (k < 1)
        k = 1;
    if (k > n - 2)
        k = n - 2;
    t = x - (double)k;
    w_m = 0.5 * t * (t - 1.0);
    w_0 = 1.0 - t * t;
    w_p = 0.5 * t * (t + 1.0);
    for (j = 0; j < 18; ++j)
        Ji[j] = w_m * Jb[18 * (k - 1) + j] + w_0 * Jb[18 * k + j] + w_p * Jb[18 * (k + 1) + j];
}

/* ---------------------------------------------------------------- small linear algebra */

/* Solve A X = B (A n x n, B n x nrhs, row-major, both overwritten; X in B) by Gaussian
 * elimination with partial pivoting (the first largest |pivot|).  0 if A is singular. */
static int solve(int n, double *A, double *B, int nrhs)
{
    int i, j, k, c;
    for (k = 0; k < n; ++k) {
        int p = k;
        double big = fabs(A[k * n + k]);
        for (i = k + 1; i < n; ++i)
            if (fabs(A[i * n + k]) > big) {
                big = fabs(A[i * n + k]);
                p = i;
            }
        if (!(big > 0.0))
            return 0;
        if (p != k) {
            for (j = 0; j < n; ++j) {
                double tmp = A[k * n + j];
                A[k * n + j] = A[p * n + j];
                A[p * n + j] = tmp;
            }
            for (c = 0; c < nrhs; ++c) {
                double tmp = B[k * nrhs + c];
                B[k * nrhs + c] = B[p * nrhs + c];
                B[p * nrhs + c] = tmp;
            }
        }
        for (i = k + 1; i < n; ++i) {
            double l = A[i * n + k] / A[k * n + k];
            if (l == 0.0)
                continue;
            for (j = k + 1; j < n; ++j)
                A[i * n + j] -= l * A[k * n + j];
            for (c = 0; c < nrhs; ++c)
                B[i * nrhs + c] -= l * B[k * nrhs + c];
        }
    }
    for (k = n - 1; k >= 0; --k)
        for (c = 0; c < nrhs; ++c) {
            double v = B[k * nrhs + c];
            for (j = k + 1; j < n; ++j)
                v -= A[k * n + j] * B[j * nrhs + c];
            B[k * nrhs + c] = v / A[k * n + k];
        }
    return 1;
}

/* M = A A^T of a row-major 3 x 6 matrix (numpy's A @ A.T: each sum over j in order). */
static void gram3(const double A[18], double M[9])
{
    int i, j, k;
    for (i = 0; i < 3; ++i)
        for (k = 0; k < 3; ++k) {
            double v = 0.0;
            for (j = 0; j < 6; ++j)
                v += A[6 * i + j] * A[6 * k + j];
            M[3 * i + k] = v;
        }
}

static double det3(const double M[9])
{
    return M[0] * (M[4] * M[8] - M[5] * M[7]) - M[1] * (M[3] * M[8] - M[5] * M[6])
           + M[2] * (M[3] * M[7] - M[4] * M[6]);
}

/* ---------------------------------------------------------------- far field */

/* body.null_space_correction; 0 when J S is near singular (Python: None). */
static int null_space_correction(const double J[18], const double S[6], int rows, const double *A, const double *e,
                                 double mu2, double dq[6])
{
    double Js[18], M[9], X[18], Ns[36], As[BODY_MAX_ROWS * 6], B[BODY_MAX_ROWS * 6];
    double G[BODY_MAX_ROWS * BODY_MAX_ROWS], y[BODY_MAX_ROWS], w[6], tr;
    int i, j, k, r;
    for (i = 0; i < 3; ++i)
        for (j = 0; j < 6; ++j)
            Js[6 * i + j] = J[6 * i + j] * S[j];
    gram3(Js, M);
    tr = M[0] + M[4] + M[8];
    if (!(tr > 0.0) || det3(M) / (0.25 * tr * tr) < BODY_EPS_M)
        return 0;
    memcpy(X, Js, sizeof X);
    if (!solve(3, M, X, 6))
        return 0;
    for (i = 0; i < 6; ++i)
        for (j = 0; j < 6; ++j)
            Ns[6 * i + j] = (i == j ? 1.0 : 0.0)
                            - (Js[i] * X[j] + Js[6 + i] * X[6 + j] + Js[12 + i] * X[12 + j]);
    for (r = 0; r < rows; ++r)
        for (j = 0; j < 6; ++j)
            As[6 * r + j] = A[6 * r + j] * S[j];
    for (r = 0; r < rows; ++r)
        for (j = 0; j < 6; ++j) {
            double v = 0.0;
            for (k = 0; k < 6; ++k)
                v += As[6 * r + k] * Ns[6 * k + j];
            B[6 * r + j] = v;
        }
    for (r = 0; r < rows; ++r)
        for (i = 0; i < rows; ++i) {
            double v = 0.0;
            for (k = 0; k < 6; ++k)
                v += B[6 * r + k] * As[6 * i + k];
            G[rows * r + i] = v;
        }
    for (r = 0; r < rows; ++r) {
        G[rows * r + r] += mu2;
        y[r] = e[r];
    }
    if (!solve(rows, G, y, 1))
        return 0;
    for (j = 0; j < 6; ++j) {
        double v = 0.0;
        for (r = 0; r < rows; ++r)
            v += B[6 * r + j] * y[r];
        w[j] = v;
    }
    for (j = 0; j < 6; ++j)
        dq[j] = S[j] * w[j];
    return 1;
}

/* body.limit_scale */
static double limit_scale(const double q_cmd[6], const double qdot0[6], const double delta[6], double dt,
                          const double lo[6], const double hi[6])
{
    double alpha = 1.0;
    int j;
    for (j = 0; j < 6; ++j) {
        double dj = delta[j] * dt, u, room, a;
        if (dj == 0.0)
            continue;
        u = q_cmd[j] + qdot0[j] * dt;
        room = dj > 0.0 ? hi[j] - u : lo[j] - u;
        a = room / dj;
        if (a < alpha)
            alpha = a > 0.0 ? a : 0.0;
    }
    return alpha;
}

/* The actuators (not yet blocked) that q_cmd + (qdot + dq) dt pushes beyond [lo, hi], as a bit mask. */
static int new_blocks(int blocked, const double q_cmd[6], const double qdot[6], const double dq[6], double dt,
                      const double lo[6], const double hi[6])
{
    int j, nw = 0;
    for (j = 0; j < 6; ++j) {
        double u;
        if (blocked >> j & 1)
            continue;
        u = q_cmd[j] + (qdot[j] + dq[j]) * dt;
        if ((dq[j] > 0.0 && u > hi[j]) || (dq[j] < 0.0 && u < lo[j]))
            nw |= 1 << j;
    }
    return nw;
}

int body_guarded_correction(const double J[18], const double s[6], int rows, const double *A, const double *e,
                            const double q_cmd[6], const double qdot0[6], double dt, const double lo[6],
                            const double hi[6], double delta[6], double *alpha)
{
    double sc[6], dq[6];
    int blocked = 0, pass, j;
    memcpy(sc, s, sizeof sc);
    for (pass = 0; pass < 3; ++pass) {
        int nw;
        if (!null_space_correction(J, sc, rows, A, e, BODY_MU2, dq))
            return 0;
        nw = new_blocks(blocked, q_cmd, qdot0, dq, dt, lo, hi);
        if (!nw)
            break;
        blocked |= nw;
        for (j = 0; j < 6; ++j)
            if (nw >> j & 1)
                sc[j] = 0.0;
    }
    *alpha = limit_scale(q_cmd, qdot0, dq, dt, lo, hi);
    for (j = 0; j < 6; ++j)
        delta[j] = *alpha * dq[j];
    return 1;
}

/* ---------------------------------------------------------------- safety layer */

/* One-sided (Hestenes) Jacobi SVD of A (m x 6, row-major): A V = W with the columns of W
 * orthogonal; sv[k] = |W[:, k]|, V (6 x 6, row-major) the right singular vectors (columns),
 * W returned (its column k is sv[k] u_k).  Deterministic: a fixed cyclic order of the pairs. */
static void jacobi_svd(int m, const double *A, double *W, double V[36], double sv[6])
{
    int p, q, i, sweep;
    memcpy(W, A, sizeof(double) * 6 * (size_t)m);
    for (i = 0; i < 36; ++i)
        V[i] = i % 7 == 0 ? 1.0 : 0.0;
    for (sweep = 0; sweep < JACOBI_SWEEPS; ++sweep) {
        int rotated = 0;
        for (p = 0; p < 5; ++p)
            for (q = p + 1; q < 6; ++q) {
                double alpha = 0.0, beta = 0.0, gamma = 0.0, zeta, t, c, s;
                for (i = 0; i < m; ++i) {
                    alpha += W[6 * i + p] * W[6 * i + p];
                    beta += W[6 * i + q] * W[6 * i + q];
                    gamma += W[6 * i + p] * W[6 * i + q];
                }
                if (gamma == 0.0 || fabs(gamma) <= JACOBI_TOL * sqrt(alpha * beta))
                    continue;
                zeta = (beta - alpha) / (2.0 * gamma);
                t = fabs(zeta) > 1e150 ? 0.5 / zeta
                                       : (zeta >= 0.0 ? 1.0 : -1.0) / (fabs(zeta) + sqrt(1.0 + zeta * zeta));
                c = 1.0 / sqrt(1.0 + t * t);
                s = c * t;
                for (i = 0; i < m; ++i) {
                    double wp = W[6 * i + p], wq = W[6 * i + q];
                    W[6 * i + p] = c * wp - s * wq;
                    W[6 * i + q] = s * wp + c * wq;
                }
                for (i = 0; i < 6; ++i) {
                    double vp = V[6 * i + p], vq = V[6 * i + q];
                    V[6 * i + p] = c * vp - s * vq;
                    V[6 * i + q] = s * vp + c * vq;
                }
                rotated = 1;
            }
        if (!rotated)
            break;
    }
    for (p = 0; p < 6; ++p) {
        double v = 0.0;
        for (i = 0; i < m; ++i)
            v += W[6 * i + p] * W[6 * i + p];
        sv[p] = sqrt(v);
    }
}

int body_safety_correction(const double J[18], const double s[6], int m, const double *N, const double *deficit,
                           const double q_cmd[6], const double qdot[6], double dt, const double lo[6],
                           const double hi[6], double dq[6])
{
    double sc[6], e[NAV_MAX_OBSTACLES], A[NAV_MAX_OBSTACLES * 6], W[NAV_MAX_OBSTACLES * 6], V[36], sv[6];
    double Js[18], P[36], B[18], M[9], y[3], d1[6], d2[6], sv0, tr;
    int keep[6], blocked = 0, pass, i, j, k;
    for (i = 0; i < m; ++i)
        e[i] = -deficit[i];
    memcpy(sc, s, sizeof sc);
    for (pass = 0; pass < 4; ++pass) {
        int nw;
        for (i = 0; i < m; ++i)
            for (j = 0; j < 6; ++j) {
                A[6 * i + j] = N[6 * i + j] * sc[j];
                if (!isfinite(A[6 * i + j]))
                    return 0;
            }
        for (i = 0; i < 3; ++i)
            for (j = 0; j < 6; ++j)
                Js[6 * i + j] = J[6 * i + j] * sc[j];
        jacobi_svd(m, A, W, V, sv);
        sv0 = sv[0];
        for (k = 1; k < 6; ++k)
            if (sv[k] > sv0)
                sv0 = sv[k];
        if (!(sv0 > 0.0))
            return 0;
        for (k = 0; k < 6; ++k)
            keep[k] = sv[k] > BODY_RCOND_SAFE * sv0;
        /* d1 = A^+ e = sum_k v_k (u_k . e) / sv_k, u_k = W[:, k] / sv_k */
        for (j = 0; j < 6; ++j)
            d1[j] = 0.0;
        for (k = 0; k < 6; ++k) {
            double ue = 0.0;
            if (!keep[k])
                continue;
            for (i = 0; i < m; ++i)
                ue += W[6 * i + k] * e[i];
            ue = ue / (sv[k] * sv[k]);
            for (j = 0; j < 6; ++j)
                d1[j] += V[6 * j + k] * ue;
        }
        /* P = I - Vr Vr^T, the exact null space of the constraints kept */
        for (i = 0; i < 6; ++i)
            for (j = 0; j < 6; ++j) {
                double v = i == j ? 1.0 : 0.0;
                for (k = 0; k < 6; ++k)
                    if (keep[k])
                        v -= V[6 * i + k] * V[6 * j + k];
                P[6 * i + j] = v;
            }
        for (i = 0; i < 3; ++i)
            for (j = 0; j < 6; ++j) {
                double v = 0.0;
                for (k = 0; k < 6; ++k)
                    v += Js[6 * i + k] * P[6 * k + j];
                B[6 * i + j] = v;
            }
        gram3(B, M);
        tr = M[0] + M[4] + M[8];
        tr = tr > 1e-300 ? tr : 1e-300; /* max(1e-300, trace) */
        for (i = 0; i < 3; ++i)
            M[4 * i] += BODY_MU2_SAFE * tr;
        for (i = 0; i < 3; ++i) {
            double v = 0.0;
            for (j = 0; j < 6; ++j)
                v += Js[6 * i + j] * d1[j];
            y[i] = -v;
        }
        if (!solve(3, M, y, 1))
            return 0;
        for (j = 0; j < 6; ++j)
            d2[j] = B[j] * y[0] + B[6 + j] * y[1] + B[12 + j] * y[2];
        for (j = 0; j < 6; ++j)
            dq[j] = sc[j] * (d1[j] + d2[j]);
        nw = new_blocks(blocked, q_cmd, qdot, dq, dt, lo, hi);
        if (!nw)
            return 1;
        blocked |= nw;
        for (j = 0; j < 6; ++j)
            if (nw >> j & 1)
                sc[j] = 0.0;
    }
    return 0;
}
