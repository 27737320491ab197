/* env_sampler.c -- the bench's random environments (softarm_fmu.evaluation.environments), compiled.
 *
 * The kernel of softarm_fmu.evaluation.env_kernel: the rejection sampler of generate() for the
 * paper, body/mixed and clutter distributions, drawing from the caller's numpy Generator
 * through numpy's own C random library (libnpyrandom: random_standard_uniform, random_normal,
 * random_bounded_uint64_fill, the functions Generator.random, .normal and .integers call), so
 * every number is drawn in numpy's order and is numpy's.  Each draw repeats the Python
 * operations on each number in the same order (_draw_goal, _path_point, _paper_draw, _body_draw,
 * _facing, Rectangle's construction, the clutter draws), and each rule decides as the Python
 * rule does (_crowded, _fits, gap_at_least, obstacle_gap with the segment distances of
 * obstacle_geometry.h, generate's final checks): the shortcuts of the gap test are bounds, sound
 * either way, and the exact gap is numpy's arithmetic.  The caller builds the obstacles from
 * the drawn numbers (what the Python sampler passes to their constructors).
 *
 * C99, no global mutable state, no allocation.
 */
#include <math.h>
#include <stdbool.h>
#include <stdint.h>

#include "numpy/random/bitgen.h"
#include "obstacle_geometry.h"

/* numpy's C random library (numpy/random/lib/libnpyrandom.a; declared in its distributions.h) */
double random_standard_uniform(bitgen_t *bitgen_state);
double random_normal(bitgen_t *bitgen_state, double loc, double scale);
void random_bounded_uint64_fill(bitgen_t *bitgen_state, uint64_t off, uint64_t rng, intptr_t cnt, bool use_masked,
                                uint64_t *out);

/* math.pi (M_PI is not C99) */
static const double PI = 3.141592653589793;

/* the obstacle kinds, in the order of environments.ALL_KINDS */
enum { K_WALL, K_PLATE, K_SPHERE, K_FLOAT_SPHERE, K_FLOAT_PLATE, K_LOW_SPHERE, K_FLOOR_BOX, K_CURTAIN, K_FENCE };
/* the families of distributions */
enum { F_PAPER = 0, F_BODY = 1, F_CLUTTER = 2 };
enum { N_BODY = 11, MAX_OBSTACLES = 16, N_KEEP = 1 + 2 * N_BODY };
/* doubles per drawn obstacle in `out_args`: sphere c[3] radius; rectangle c[3] u[3] v[3] size[2]; box c[3] size[3] */
#define ARGS 11

/* The spec's numbers, in the order softarm_fmu.evaluation.env_kernel packs them. */
typedef struct {
    double goal_distance[2], goal_height[2], n_obstacles[2], along[2], lateral_sigma, yaw, max_walls, max_fences;
    double wall_width[2], wall_top, plate_width[2], plate_height[2], plate_dip[2], sphere_radius[2], sphere_lift[2];
    double float_radius[2], float_vertical[2], float_plate_w[2], float_plate_h[2], low_radius[2], low_depth[2];
    double box_side[2], box_height[2], curtain_width[2], curtain_dip[2], fence_width[2], fence_height[2], min_gap;
    /* clutter */
    double vertical[2], rect_width[2], rect_height[2], rect_yaw, p_sphere;
    /* the rules' constants: r, r + GOAL_MARGIN, SENSOR_RANGE + GOAL_MARGIN, GOAL_MARGIN, GAP_SLACK */
    double r, keep_gap, sensor_gap, goal_margin, gap_slack;
} spec_t;
#define SPEC_DOUBLES ((int)(sizeof(spec_t) / sizeof(double)))

typedef struct {
    int kind, cls;        /* kind (enum above), class OD_SPHERE / OD_RECT / OD_BOX */
    double p[OD_PAR];     /* the built obstacle, as obstacle_geometry.h reads it */
    double bound, core;   /* bounding radius; sphere radius, 0 for a polytope */
    double args[ARGS];    /* the constructor's numbers */
} obst;

typedef struct {
    bitgen_t *bg;
    const spec_t *sp;
    const double *tip0, *body0;
    double goal[3], psi, keep[N_KEEP][3];
} ctx;

static double uniform(ctx *c, double lo, double hi) { return lo + (hi - lo) * random_standard_uniform(c->bg); }

/* Generator.integers(lo, hi): [lo, hi) */
static long integers(ctx *c, long lo, long hi) {
    if (hi - 1 - lo == 0)
        return lo;
    uint64_t out;
    random_bounded_uint64_fill(c->bg, (uint64_t)lo, (uint64_t)(hi - 1 - lo), 1, false, &out);
    return (long)(int64_t)out;
}

static double dot3(const double *a, const double *b) { return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]; }

static void make_sphere(obst *o, int kind, double x, double y, double z, double rad) {
    o->kind = kind;
    o->cls = OD_SPHERE;
    o->args[0] = o->p[0] = x;
    o->args[1] = o->p[1] = y;
    o->args[2] = o->p[2] = z;
    o->args[3] = o->p[3] = rad;
    o->bound = o->core = rad;
}

/* Rectangle(c, u, v, (w, h)): its __post_init__ in scalar arithmetic */
static void make_rect(obst *o, int kind, const double *c, const double *u, const double *v, double w, double h) {
    o->kind = kind;
    o->cls = OD_RECT;
    for (int i = 0; i < 3; ++i) {
        o->args[i] = c[i];
        o->args[3 + i] = u[i];
        o->args[6 + i] = v[i];
    }
    o->args[9] = w;
    o->args[10] = h;
    double nu = sqrt(dot3(u, u));
    double un[3] = {u[0] / nu, u[1] / nu, u[2] / nu};
    double k = dot3(v, un);
    double vv[3] = {v[0] - k * un[0], v[1] - k * un[1], v[2] - k * un[2]};
    double nv = sqrt(dot3(vv, vv));
    double vn[3] = {vv[0] / nv, vv[1] / nv, vv[2] / nv};
    double *p = o->p;
    for (int i = 0; i < 3; ++i) {
        p[i] = c[i];
        p[3 + i] = un[i];
        p[6 + i] = vn[i];
    }
    p[9] = un[1] * vn[2] - un[2] * vn[1];
    p[10] = un[2] * vn[0] - un[0] * vn[2];
    p[11] = un[0] * vn[1] - un[1] * vn[0];
    p[12] = 0.5 * w;
    p[13] = 0.5 * h;
    o->bound = 0.5 * hypot(w, h);
    o->core = 0.0;
}

static void make_box(obst *o, int kind, const double *c, const double *size) {
    o->kind = kind;
    o->cls = OD_BOX;
    for (int i = 0; i < 3; ++i) {
        o->args[i] = o->p[i] = c[i];
        o->args[3 + i] = size[i];
        o->p[3 + i] = 0.5 * size[i];
    }
    o->bound = norm3(0.5 * size[0], 0.5 * size[1], 0.5 * size[2]); /* a bound: only decides where sound */
    o->core = 0.0;
}

/* _facing(psi, yaw): u horizontal, v = e_z */
static void facing(double psi, double yaw, double *u, double *v) {
    double n0 = cos(psi + yaw), n1 = sin(psi + yaw);
    u[0] = -n1;
    u[1] = n0;
    u[2] = 0.0;
    v[0] = 0.0;
    v[1] = 0.0;
    v[2] = 1.0;
}

/* _path_point */
static void path_point(ctx *c, double *p) {
    const spec_t *sp = c->sp;
    double s = uniform(c, sp->along[0], sp->along[1]);
    double off = random_normal(c->bg, 0.0, sp->lateral_sigma);
    double lat[3] = {-sin(c->psi), cos(c->psi), 0.0};
    for (int i = 0; i < 3; ++i)
        p[i] = c->tip0[i] + s * (c->goal[i] - c->tip0[i]) + off * lat[i];
}

/* _draw_goal: heading, goal, and the points obstacles keep clear of */
static void draw_goal(ctx *c) {
    const spec_t *sp = c->sp;
    double psi = uniform(c, -PI, PI);
    double dist = uniform(c, sp->goal_distance[0], sp->goal_distance[1]);
    double hz = uniform(c, sp->goal_height[0], sp->goal_height[1]);
    c->psi = psi;
    c->goal[0] = c->tip0[0] + dist * cos(psi) + 0.0;
    c->goal[1] = c->tip0[1] + dist * sin(psi) + 0.0;
    c->goal[2] = 0.0 + dist * 0.0 + hz;
    for (int i = 0; i < 3; ++i)
        c->keep[0][i] = c->goal[i];
    double step = (c->goal[2] - 0.0) / (N_BODY - 1); /* np.linspace(0, goal_z, N_BODY) */
    for (int k = 0; k < N_BODY; ++k) {
        c->keep[1 + k][0] = c->goal[0];
        c->keep[1 + k][1] = c->goal[1];
        c->keep[1 + k][2] = k == N_BODY - 1 ? c->goal[2] : (double)k * step + 0.0;
        for (int i = 0; i < 3; ++i)
            c->keep[1 + N_BODY + k][i] = c->body0[3 * k + i];
    }
}

/* _paper_draw (kind < 0: drawn here) */
static void paper_draw(ctx *c, const int *kinds, int n_kinds, int kind, obst *o) {
    const spec_t *sp = c->sp;
    if (kind < 0)
        kind = kinds[integers(c, 0, n_kinds)];
    double p[3], u[3], v[3];
    path_point(c, p);
    if (kind == K_WALL) {
        facing(c->psi, uniform(c, -sp->yaw, sp->yaw), u, v);
        double w = uniform(c, sp->wall_width[0], sp->wall_width[1]);
        double cc[3] = {p[0], p[1], 0.5 * sp->wall_top};
        make_rect(o, kind, cc, u, v, w, sp->wall_top);
    } else if (kind == K_PLATE) {
        facing(c->psi, uniform(c, -sp->yaw, sp->yaw), u, v);
        double w = uniform(c, sp->plate_width[0], sp->plate_width[1]);
        double h = uniform(c, sp->plate_height[0], sp->plate_height[1]);
        double lower = p[2] - uniform(c, sp->plate_dip[0], sp->plate_dip[1]);
        double cc[3] = {p[0], p[1], lower + 0.5 * h};
        make_rect(o, kind, cc, u, v, w, h);
    } else { /* K_SPHERE */
        double rad = uniform(c, sp->sphere_radius[0], sp->sphere_radius[1]);
        double lift = uniform(c, sp->sphere_lift[0], sp->sphere_lift[1]);
        make_sphere(o, kind, p[0] + 0.0, p[1] + 0.0, p[2] + lift * rad, rad);
    }
}

/* _body_draw: 0 where the kind does not fit here (None) */
static int body_draw(ctx *c, const int *kinds, int n_kinds, obst *o) {
    const spec_t *sp = c->sp;
    int kind = kinds[integers(c, 0, n_kinds)];
    if (kind == K_WALL || kind == K_PLATE || kind == K_SPHERE) {
        paper_draw(c, kinds, n_kinds, kind, o);
        return 1;
    }
    double p[3], u[3], v[3];
    path_point(c, p);
    double zp = p[2];
    if (kind == K_FLOAT_SPHERE) {
        double z = zp + uniform(c, sp->float_vertical[0], sp->float_vertical[1]);
        double rad = uniform(c, sp->float_radius[0], sp->float_radius[1]);
        make_sphere(o, kind, p[0] + 0.0, p[1] + 0.0, z, rad);
    } else if (kind == K_FLOAT_PLATE) {
        facing(c->psi, uniform(c, -sp->yaw, sp->yaw), u, v);
        double cc[3] = {p[0] + 0.0, p[1] + 0.0, zp + uniform(c, sp->float_vertical[0], sp->float_vertical[1])};
        double w = uniform(c, sp->float_plate_w[0], sp->float_plate_w[1]);
        double h = uniform(c, sp->float_plate_h[0], sp->float_plate_h[1]);
        make_rect(o, kind, cc, u, v, w, h);
    } else if (kind == K_LOW_SPHERE) {
        double rad = uniform(c, sp->low_radius[0], sp->low_radius[1]);
        double lo = sp->low_depth[0] + sp->r, hi = sp->low_depth[1] * zp;
        double depth = uniform(c, lo, hi > lo ? hi : lo); /* max(hi, lo) */
        double cz = zp - depth - rad;
        if (cz < rad)
            return 0;
        make_sphere(o, kind, p[0], p[1], cz, rad);
    } else if (kind == K_FLOOR_BOX) {
        double a = uniform(c, sp->box_height[0], sp->box_height[1]), b = zp - sp->r - sp->goal_margin;
        double h = b < a ? b : a; /* Python's min(a, b) */
        if (h <= 0.005)
            return 0;
        double size[3];
        size[0] = uniform(c, sp->box_side[0], sp->box_side[1]);
        size[1] = uniform(c, sp->box_side[0], sp->box_side[1]);
        size[2] = h;
        double cc[3] = {p[0], p[1], 0.5 * h};
        make_box(o, kind, cc, size);
    } else if (kind == K_CURTAIN) {
        facing(c->psi, uniform(c, -sp->yaw, sp->yaw), u, v);
        double w = uniform(c, sp->curtain_width[0], sp->curtain_width[1]);
        double lower = zp - uniform(c, sp->curtain_dip[0], sp->curtain_dip[1]);
        double cc[3] = {p[0], p[1], 0.5 * (lower + sp->wall_top)};
        make_rect(o, kind, cc, u, v, w, sp->wall_top - lower);
    } else { /* K_FENCE */
        facing(c->psi, uniform(c, -sp->yaw, sp->yaw), u, v);
        double w = uniform(c, sp->fence_width[0], sp->fence_width[1]);
        double h = uniform(c, sp->fence_height[0], sp->fence_height[1]) * zp;
        double cc[3] = {p[0], p[1], 0.5 * h};
        make_rect(o, kind, cc, u, v, w, h);
    }
    return 1;
}

static double sd_of(const obst *o, const double *x) { return sd(o->cls, o->p, x[0], x[1], x[2]); }

/* the corners' edges of a rectangle (4) or a box (12): obstacles.Rectangle/Box.corners, environments._edges */
static int edges_of(const obst *o, double e0[12][3], double e1[12][3]) {
    const double *p = o->p;
    if (o->cls == OD_RECT) {
        static const double su[4] = {-1.0, 1.0, 1.0, -1.0}, sv[4] = {-1.0, -1.0, 1.0, 1.0};
        double cn[4][3];
        for (int k = 0; k < 4; ++k)
            for (int i = 0; i < 3; ++i)
                cn[k][i] = p[i] + su[k] * p[12] * p[3 + i] + sv[k] * p[13] * p[6 + i];
        for (int k = 0; k < 4; ++k)
            for (int i = 0; i < 3; ++i) {
                e0[k][i] = cn[k][i];
                e1[k][i] = cn[(k + 1) % 4][i];
            }
        return 4;
    }
    double cn[8][3];
    for (int k = 0; k < 8; ++k) { /* (sx, sy, sz) in binary order */
        const double s[3] = {(k & 4) ? 1.0 : -1.0, (k & 2) ? 1.0 : -1.0, (k & 1) ? 1.0 : -1.0};
        for (int i = 0; i < 3; ++i)
            cn[k][i] = p[i] + s[i] * p[3 + i];
    }
    int m = 0;
    for (int a = 0; a < 8; ++a)
        for (int b = a + 1; b < 8; ++b) {
            int x = a ^ b;
            if (x == 1 || x == 2 || x == 4) {
                for (int i = 0; i < 3; ++i) {
                    e0[m][i] = cn[a][i];
                    e1[m][i] = cn[b][i];
                }
                ++m;
            }
        }
    return m;
}

/* environments.obstacle_gap */
static double obstacle_gap(const obst *a, const obst *b) {
    if (a->cls == OD_SPHERE)
        return sd_of(b, a->p) - a->p[3];
    if (b->cls == OD_SPHERE)
        return sd_of(a, b->p) - b->p[3];
    double best = INFINITY, e0[12][3], e1[12][3];
    const obst *pairs[2][2] = {{a, b}, {b, a}};
    for (int t = 0; t < 2; ++t) {
        const obst *p = pairs[t][0], *q = pairs[t][1];
        int m = edges_of(p, e0, e1);
        frame f = frame_of(q->cls, q->p);
        double lo = INFINITY;
        for (int k = 0; k < m; ++k) {
            double s = segment_distance(q->cls, q->p, &f, e0[k], e1[k]);
            lo = s < lo ? s : lo;
        }
        best = lo < best ? lo : best;
    }
    return best;
}

/* _gap_by_centres: 1 or 0 where the centres' bounds decide, else -1 */
static int gap_by_centres(const obst *a, const obst *b, double min_gap, double slack) {
    double centre = norm3(a->p[0] - b->p[0], a->p[1] - b->p[1], a->p[2] - b->p[2]);
    if (centre - a->bound - b->bound >= min_gap + slack)
        return 1;
    double near = centre - a->core - b->core;
    if ((near > 0.0 ? near : 0.0) < min_gap - slack)
        return 0;
    return -1;
}

/* gap_at_least: obstacle_gap(a, b) >= min_gap */
static int gap_at_least(const obst *a, const obst *b, double min_gap, double slack) {
    int d = gap_by_centres(a, b, min_gap, slack);
    return d >= 0 ? d : obstacle_gap(a, b) >= min_gap;
}

/* _placed (_crowded, then _fits): every rule must hold, so _crowded's early centres test, which
 * gap_at_least makes too, is not repeated */
static int fits(ctx *c, const obst *o, const obst *placed, int n_placed) {
    const spec_t *sp = c->sp;
    for (int j = 0; j < n_placed; ++j)
        if (!gap_at_least(o, &placed[j], sp->min_gap, sp->gap_slack))
            return 0;
    if (sd_of(o, c->tip0) < sp->sensor_gap)
        return 0;
    double lo = INFINITY;
    for (int k = 0; k < N_KEEP; ++k) {
        double d = sd_of(o, c->keep[k]);
        lo = d < lo ? d : lo;
    }
    return !(lo < sp->keep_gap);
}

static int count_kind(const obst *placed, int n, int kind) {
    int k = 0;
    for (int j = 0; j < n; ++j)
        k += placed[j].kind == kind;
    return k;
}

/* _draw_paper / _draw_body: the number of obstacles placed (0: none, redraw) */
static int draw_rules(ctx *c, int family, const int *kinds, int n_kinds, int tries, obst *placed) {
    const spec_t *sp = c->sp;
    draw_goal(c);
    int n = 0;
    long count = integers(c, (long)sp->n_obstacles[0], (long)sp->n_obstacles[1] + 1);
    for (long k = 0; k < count && n < MAX_OBSTACLES; ++k)
        for (int t = 0; t < tries; ++t) {
            obst o;
            if (family == F_PAPER) {
                paper_draw(c, kinds, n_kinds, -1, &o);
                if (o.kind == K_WALL && count_kind(placed, n, K_WALL) >= sp->max_walls)
                    continue;
            } else {
                if (!body_draw(c, kinds, n_kinds, &o))
                    continue;
                if ((o.kind == K_WALL || o.kind == K_CURTAIN) &&
                    count_kind(placed, n, K_WALL) + count_kind(placed, n, K_CURTAIN) >= sp->max_walls)
                    continue;
                if (o.kind == K_FENCE && count_kind(placed, n, K_FENCE) >= sp->max_fences)
                    continue;
            }
            if (!fits(c, &o, placed, n))
                continue;
            placed[n++] = o;
            break;
        }
    return n;
}

/* _draw_clutter */
static int draw_clutter(ctx *c, obst *placed) {
    const spec_t *sp = c->sp;
    double psi = uniform(c, -PI, PI);
    double dist = uniform(c, sp->goal_distance[0], sp->goal_distance[1]);
    double hz = uniform(c, sp->goal_height[0], sp->goal_height[1]);
    double dh[3] = {cos(psi), sin(psi), 0.0};
    c->psi = psi;
    c->goal[0] = c->tip0[0] + dist * dh[0] + 0.0;
    c->goal[1] = c->tip0[1] + dist * dh[1] + 0.0;
    c->goal[2] = 0.0 + dist * dh[2] + hz;
    double lat[3] = {-dh[1], dh[0], 0.0};
    int n = 0;
    long count = integers(c, (long)sp->n_obstacles[0], (long)sp->n_obstacles[1] + 1);
    for (long k = 0; k < count && n < MAX_OBSTACLES; ++k) {
        double s = uniform(c, sp->along[0], sp->along[1]);
        double nrm = random_normal(c->bg, 0.0, sp->lateral_sigma);
        double vert = uniform(c, sp->vertical[0], sp->vertical[1]);
        double cc[3];
        for (int i = 0; i < 3; ++i)
            cc[i] = c->tip0[i] + s * (c->goal[i] - c->tip0[i]) + nrm * lat[i] + (i == 2 ? vert : 0.0);
        if (random_standard_uniform(c->bg) < sp->p_sphere) {
            make_sphere(&placed[n], K_SPHERE, cc[0], cc[1], cc[2], uniform(c, sp->sphere_radius[0], sp->sphere_radius[1]));
        } else {
            double u[3], v[3];
            facing(psi, uniform(c, -sp->rect_yaw, sp->rect_yaw), u, v);
            double w = uniform(c, sp->rect_width[0], sp->rect_width[1]);
            double h = uniform(c, sp->rect_height[0], sp->rect_height[1]);
            make_rect(&placed[n], K_PLATE, cc, u, v, w, h);
        }
        ++n;
    }
    return n;
}

/* generate()'s checks of a drawn environment: the goal, the start body and the start tip clear */
static int final_checks(ctx *c, const obst *placed, int n) {
    const spec_t *sp = c->sp;
    double g = INFINITY, b = INFINITY, t = INFINITY;
    for (int j = 0; j < n; ++j) {
        double d = sd_of(&placed[j], c->goal);
        g = d < g ? d : g;
        for (int k = 0; k < N_BODY; ++k) {
            double e = sd_of(&placed[j], c->body0 + 3 * k);
            b = e < b ? e : b;
        }
        d = sd_of(&placed[j], c->tip0);
        t = d < t ? d : t;
    }
    return !(g < sp->keep_gap) && !(b < sp->keep_gap) && !(t < sp->sensor_gap);
}

/* The environment of the Generator behind `bitgen`: up to `max_tries` draws of the family's
 * rules.  Writes goal (3), the obstacles' kinds, classes and constructor numbers (ARGS each)
 * and returns their count (>= 1), 0 when no environment was found in max_tries attempts, or
 * -1 for a spec of the wrong size, -2 for more obstacles than the buffers hold. */
int softarm_env_sample(void *bitgen, int family, const double *spec, int spec_doubles, const int *kinds, int n_kinds,
                       const double *tip0, const double *body0, int max_tries, int obstacle_tries, double *goal,
                       int *out_kind, int *out_cls, double *out_args) {
    if (spec_doubles != SPEC_DOUBLES)
        return -1;
    const spec_t *sp = (const spec_t *)(const void *)spec;
    if (sp->n_obstacles[1] > MAX_OBSTACLES)
        return -2;
    ctx c = {(bitgen_t *)bitgen, sp, tip0, body0, {0.0, 0.0, 0.0}, 0.0, {{0.0}}};
    obst placed[MAX_OBSTACLES];
    for (int attempt = 0; attempt < max_tries; ++attempt) {
        int n = family == F_CLUTTER ? draw_clutter(&c, placed)
                                    : draw_rules(&c, family, kinds, n_kinds, obstacle_tries, placed);
        if (n == 0 || !final_checks(&c, placed, n))
            continue;
        for (int i = 0; i < 3; ++i)
            goal[i] = c.goal[i];
        for (int j = 0; j < n; ++j) {
            out_kind[j] = placed[j].kind;
            out_cls[j] = placed[j].cls;
            for (int i = 0; i < ARGS; ++i)
                out_args[ARGS * j + i] = placed[j].args[i];
        }
        return n;
    }
    return 0;
}

/* The number of doubles of the spec this kernel reads (checked by the caller's packing). */
int softarm_env_spec_doubles(void) { return SPEC_DOUBLES; }

/* n rounds of the draws the sampler makes -- Generator.random(), .normal(0, 0.02), .integers(1, 4),
 * .integers(9), .integers(1) -- into out (5 n), for the caller to compare with numpy's. */
void softarm_env_probe(void *bitgen, int n, double *out) {
    ctx c = {(bitgen_t *)bitgen, 0, 0, 0, {0.0, 0.0, 0.0}, 0.0, {{0.0}}};
    for (int i = 0; i < n; ++i) {
        out[5 * i] = random_standard_uniform(c.bg);
        out[5 * i + 1] = random_normal(c.bg, 0.0, 0.02);
        out[5 * i + 2] = (double)integers(&c, 1, 4);
        out[5 * i + 3] = (double)integers(&c, 0, 9);
        out[5 * i + 4] = (double)integers(&c, 0, 1);
    }
}
