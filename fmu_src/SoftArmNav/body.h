/*
 * body.h - whole-body ("body") avoidance pieces of the controller, no FMI.
 *
 * A C transcription of softarm_fmu/controller/body.py: the body sensor
 * (BodySensor.sense, closest_on_arc, arc_point), the Jacobian at a closest
 * point (jacobian_at), the far-field null-space correction
 * (null_space_correction, guarded_correction, limit_scale) and the safety
 * layer's task-priority inversion (safety_correction).  The scalar code keeps
 * the Python operation order; where Python uses numpy linear algebra
 * (matrix products, np.linalg.solve / det / svd) the C uses plain sums,
 * Gaussian elimination with partial pivoting and a one-sided Jacobi SVD with
 * the same rank rule, so those results agree to rounding, not bit for bit.
 * No global mutable state.
 */
#ifndef SOFTARMNAV_BODY_H
#define SOFTARMNAV_BODY_H

#include "nav.h"

/* Damping mu^2 of the far-field least squares (body.MU2). */
#define BODY_MU2 2.5e-3
/* Golden-section resolution [m of arc] and coarse samples (body.GOLDEN_TOL, N_COARSE). */
#define BODY_GOLDEN_TOL 1e-7
#define BODY_N_COARSE 9
/* A closest point with s >= (1 - TIP_END) l is the tip's (body.TIP_END). */
#define BODY_TIP_END 1e-6
/* Safety layer: relative damping of the tip restoration, rank tolerance (body.MU2_SAFE, RCOND_SAFE). */
#define BODY_MU2_SAFE 1e-7
#define BODY_RCOND_SAFE 1e-6
/* Most rows of the stacked body Jacobians (3 per reading). */
#define BODY_MAX_ROWS (3 * NAV_MAX_OBSTACLES)

/* One obstacle sensed by the body (body.BodyReading). */
typedef struct {
    int index;          /* the obstacle's row (0-based) */
    double s;           /* arc length of the closest arc point */
    double point[3];    /* that arc point */
    double r_o[3];      /* from it to the obstacle's closest surface point (into the material when inside) */
    int inside;         /* the centre line is inside the solid */
    double distance;    /* |r_o| (BodyReading.distance) */
} body_reading;

/* body.arc_point */
void body_arc_point(double bx, double by, double kappa, double phi, double s, double p[3]);
/* BodySensor.sense: every obstacle closer than r_l to the arc, nearest first (stable); the count. */
int body_sense(const nav_config *cfg, double bx, double by, double kappa, double phi, double l,
               body_reading out[NAV_MAX_OBSTACLES]);
/* jacobian_at: Ji (3x6 row-major) at the length fraction sigma of J_body (n x 3 x 6, n >= 2). */
void body_jacobian_at(const double *J_body, int n, double sigma, double Ji[18]);
/* guarded_correction: 1 and the scaled correction delta (alpha applied) or 0 when none is possible. */
int body_guarded_correction(const double J[18], const double s[6], int rows, const double *A, const double *e,
                            const double q_cmd[6], const double qdot0[6], double dt, const double lo[6],
                            const double hi[6], double delta[6], double *alpha);
/* safety_correction: 1 and dq, or 0 when no correction within [lo, hi] exists.
 * N: m rows of 6 (the constraint rows n_i^T J_i), deficit: m values. */
int body_safety_correction(const double J[18], const double s[6], int m, const double *N, const double *deficit,
                           const double q_cmd[6], const double qdot[6], double dt, const double lo[6],
                           const double hi[6], double dq[6]);

#endif /* SOFTARMNAV_BODY_H */
