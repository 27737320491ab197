/*
 * model.h - physics of the SoftArm plant: inflatable arm (constant-curvature
 * beam bent by three tendons and lengthened by pressure) on a planar mobile
 * base, with first-order, rate-limited, range-limited actuators.
 *
 * No FMI in here: this is plain C99 used by the FMI 2.0 and 3.0 glue and by
 * the C test driver.  The equations are those of docs/model.md (kinematics, actuator dynamics; the
 * project's decisions where the paper is garbled or ambiguous):
 *
 *   q = [x_b, y_b, f1, f2, f3, p]                    (this order everywhere)
 *   r_i = r [cos(2 pi i/3), sin(2 pi i/3), 0]        (i = 1, 2, 3)
 *   M   = sum_i r_i x (0, 0, -f_i)                   (physical sign: the arm
 *                                                     bends towards the tendon
 *                                                     that pulls hardest; the
 *                                                     paper's eq. 1 prints +f_i)
 *   k   = (M_y, -M_x) / (E I),  I = pi r^4 / 2,  A = pi r^2
 *   kappa = |k|, phi = atan2(k_y, k_x), phi := 0 when kappa = 0
 *   F_tot = (p - p0) A - sum_i f_i,   l = l0 (1 + F_tot / (E A))
 *   theta = kappa l,  g1 = (1 - cos theta)/theta^2,  g2 = sin theta / theta
 *   arm frame: x = k_x l^2 g1, y = k_y l^2 g1, z = l g2
 *   world:     x_tip = [x_b, y_b, 0] + arm;  body point at s: l -> s
 *   J = d x_tip / d q, J_body[k] = d body[k] / d q: chain rule through
 *   (k_x, k_y, l), whose map from (f1, f2, f3, p) is constant
 *   tip tangent t = (k_x l g2, k_y l g2, cos theta)
 *
 * cos(2 pi i/3) and sin(2 pi i/3) are used with their exact values
 * (-1/2, -1/2, 1) and (sqrt(3)/2, -sqrt(3)/2, 0), so equal tensions give
 * k = 0 exactly.  g1, g2 and cos(theta) are even in theta and are evaluated as
 * functions of s = theta^2 = |k|^2 l^2 (Taylor series below s = 2, stable
 * closed forms above), which keeps the map q -> tip analytic at kappa = 0.
 *
 * Actuator j with set-point u_j (held constant over a co-simulation step):
 *   u_c = clamp(u_j, q_min_j, q_max_j)
 *   dq_j/dt = clip((u_c - q_j)/tau_j, -R_j, R_j),   R_j = rate_max_j, 0 = none
 *   tau_j = 0: ideal actuator (docs/model.md#ideal-actuator: "state = clamped set-point"): in
 *   co-simulation q_j = u_c after every step, whatever R_j; the rate limit
 *   only acts together with a lag.  Model Exchange needs tau_j > 0.
 */
#ifndef SOFTARM_MODEL_H
#define SOFTARM_MODEL_H

#include <stddef.h>

#include "vr.h" /* SOFTARM_N_BODY, from softarm_fmu/variables.py (plain defines, no FMI) */

#define SA_NQ 6        /* actuator coordinates */
#define SA_NBODY SOFTARM_N_BODY /* backbone samples s = l i/(SA_NBODY - 1), i = 0..SA_NBODY-1 */

/* Indices into q. */
enum { SA_XB = 0, SA_YB = 1, SA_F1 = 2, SA_F2 = 3, SA_F3 = 4, SA_P = 5 };

/* Parameters (all fixed). */
typedef struct {
    double r;                /* cross-section radius = tendon offset [m] */
    double E;                /* Young's modulus [Pa] */
    double p0;               /* relaxed pressure [Pa] */
    double l0;               /* relaxed length [m] */
    double tau[SA_NQ];       /* time constants [s], 0 = ideal */
    double rate_max[SA_NQ];  /* rate limits [unit/s], 0 = none */
    double q_min[SA_NQ];     /* range, lower bounds */
    double q_max[SA_NQ];     /* range, upper bounds */
} sa_params;

/* Configuration outputs computed from q (or their directional derivatives). */
typedef struct {
    double kappa;                 /* curvature [1/m] */
    double phi;                   /* bending-plane angle [rad] */
    double length;                /* arm length l [m] */
    double x_tip[3];              /* tip, world frame [m] */
    double t_tip[3];              /* unit tangent at the tip */
    double J[3][SA_NQ];           /* d x_tip / d q, row-major */
    double body[SA_NBODY][3];     /* backbone points, base (s=0) to tip (s=l) */
} sa_kin;

/* The model at one point, or its directional derivative along a seed: what
 * the calculated variables are read from (model_vars.h). */
typedef struct {
    double q[SA_NQ];              /* actuator states */
    double der[SA_NQ];            /* dq/dt */
    sa_kin kin;                   /* configuration outputs */
    /* d body[k] / d q (sa_body_jacobian), row-major; deferred: computed only
     * when read (model_vars.h, SA_VAR_DEFERRED) */
    double J_body[SA_NBODY][3][SA_NQ];
} sa_point;

/* The even shape functions of s = theta^2 and their first two derivatives
 * with respect to s: g1 = (1 - cos theta)/theta^2, g2 = sin theta/theta,
 * gc = cos theta.  out[0] = value, out[1] = d/ds, out[2] = d^2/ds^2.
 * s must be >= 0. */
void sa_shape_functions(double s, double g1[3], double g2[3], double gc[3]);

/* Curvature vector k = (k_x, k_y) and length l at q. */
void sa_curvature_length(const sa_params *p, const double q[SA_NQ],
                         double *kx, double *ky, double *l);

/* All configuration outputs at q: kappa, phi, length, x_tip, t_tip, the exact
 * Jacobian J and the backbone. */
void sa_kinematics(const sa_params *p, const double q[SA_NQ], sa_kin *out);

/* Directional derivative of every field of sa_kin at q along dq (exact,
 * analytic: hyper-dual evaluation; dJ needs the second derivatives of x_tip).
 * kappa and phi are not differentiable at kappa = 0: their derivatives are
 * returned as 0 there. */
void sa_kinematics_dir(const sa_params *p, const double q[SA_NQ],
                       const double dq[SA_NQ], sa_kin *dout);

/* The exact Jacobians of the backbone points, J_body[k][c][j] = d body[k][c]
 * / d q[j] (hyper-dual: two passes per point).  The base point (k = 0) has
 * the identity's base columns and 0 elsewhere; the tip (k = SA_NBODY - 1)
 * equals sa_kin.J bit for bit (the same arithmetic). */
void sa_body_jacobian(const sa_params *p, const double q[SA_NQ], double J_body[SA_NBODY][3][SA_NQ]);

/* Directional derivative of J_body at q along dq (exact: second derivatives
 * from the e1e2 parts, three hyper-dual passes per point); the tip row is
 * sa_kinematics_dir's dJ. */
void sa_body_jacobian_dir(const sa_params *p, const double q[SA_NQ], const double dq[SA_NQ],
                          double dJ_body[SA_NBODY][3][SA_NQ]);

/* Actuator dynamics at the current point: der[j] = dq_j/dt for set-points u,
 * saturated[j] = 1 if u_j was clamped or the rate limit is active.  Either
 * output pointer may be NULL. */
void sa_actuator_derivative(const sa_params *p, const double q[SA_NQ],
                            const double u[SA_NQ], double der[SA_NQ],
                            int saturated[SA_NQ]);

/* Saturation pattern for Model Exchange events, with u held constant.
 * saturated[j] = 1 if u_j is clamped, or if actuator j stays rate-limited for
 * longer than horizon (>= 0) from now; with constant u the rate limit can
 * only end (|u_c - q| decreases monotonically), after (|u_c - q| - R tau)/R.
 * A limit that ends within horizon counts as ended, so that a time event at
 * the predicted end finds it ended despite rounding in the integrated state.
 * Returns the time until the first actuator counted as rate-limited leaves
 * its limit (> horizon), or HUGE_VAL if none is.  saturated may be NULL. */
double sa_actuator_pattern(const sa_params *p, const double q[SA_NQ], const double u[SA_NQ],
                           double horizon, int saturated[SA_NQ]);

/* Directional derivative of der along (dq, du): piecewise linear, 0 where
 * rate-limited (or tau = 0), -dq/tau + du/tau otherwise, with the du term 0
 * where the set-point is clamped.  For tau = 0, der = 0 (no finite rate). */
void sa_actuator_derivative_dir(const sa_params *p, const double q[SA_NQ],
                                const double u[SA_NQ], const double dq[SA_NQ],
                                const double du[SA_NQ], double dder[SA_NQ]);

/* Directional derivative of every field of sa_point at (q, u) along
 * (dq, du): q along dq, der by sa_actuator_derivative_dir, kin by
 * sa_kinematics_dir, J_body by sa_body_jacobian_dir. */
void sa_point_dir(const sa_params *p, const double q[SA_NQ], const double u[SA_NQ],
                  const double dq[SA_NQ], const double du[SA_NQ], sa_point *d);

/* Nominal values of the states: max(|q_min|, |q_max|), 1 where that is 0
 * or not finite. */
void sa_state_nominals(const sa_params *p, double x[SA_NQ]);

/* Exact (closed-form) integration of the actuator dynamics over h >= 0 with u
 * held constant: a linear rate-limited phase until |u_c - q| = R tau, then the
 * exponential lag; tau = 0: q1 = u_c.  q1 may alias q0.  saturated[j] = 1 if u_j was clamped or
 * the rate limit was active during the step (may be NULL). */
void sa_actuator_step(const sa_params *p, const double q0[SA_NQ],
                      const double u[SA_NQ], double h, double q1[SA_NQ],
                      int saturated[SA_NQ]);

/* Physical bounds of the parameters and states (SI units; sa_check_value). */
/* r, E, l0, p0: declared in softarm_fmu/variables.py (min/max), generated into vr.h */
#define SA_R_MIN SOFTARM_MIN_r     /* r [m] */
#define SA_R_MAX SOFTARM_MAX_r
#define SA_E_MIN SOFTARM_MIN_E     /* E [Pa] */
#define SA_E_MAX SOFTARM_MAX_E
#define SA_L0_MIN SOFTARM_MIN_l0   /* l0 [m] */
#define SA_L0_MAX SOFTARM_MAX_l0
#define SA_P_MAX SOFTARM_MAX_p0    /* |p0|, |p|, |q_min[6]|, |q_max[6]| [Pa] */
#define SA_XY_MAX 1e6     /* |x_b|, |y_b| and their range [m] */
#define SA_F_MAX 1e9      /* |f_i| and their range [N] */

/* Validation.  Each returns 0 if valid; otherwise 1 and writes a message that
 * names the variable (1-based element index as in the FMI 2.0 names), e.g.
 * "r = -0.1 must be > 0", into msg (size n, always NUL-terminated).
 *
 * sa_check_value: the rule for one element of the variable called name
 *   ("r", "E", "l0": finite and > 0; "p0", "q_min", "q_max", "q_cmd", "q":
 *   finite; "tau", "rate_max": finite and >= 0; other names: no rule), and
 *   the physical bounds above: r in [SA_R_MIN, SA_R_MAX], E in [SA_E_MIN,
 *   SA_E_MAX], l0 in [SA_L0_MIN, SA_L0_MAX], |p0| <= SA_P_MAX; q, q_min and
 *   q_max elementwise within +-(SA_XY_MAX, SA_XY_MAX, SA_F_MAX x 3,
 *   SA_P_MAX).  q_cmd has no bound: it is clamped into [q_min, q_max].
 *   index1 = 0 for a scalar, k (1-based) for element k of an array.
 * sa_check_param_values: the rule of every parameter element.
 * sa_check_params: sa_check_param_values, and q_min <= q_max elementwise.
 * sa_check_start: q finite and inside [q_min, q_max].
 * sa_check_model_exchange: tau > 0 for all actuators (an ideal actuator has
 *   no continuous state, so Model Exchange cannot represent it). */
int sa_check_value(const char *name, size_t index1, double v, char *msg, size_t n);
int sa_check_param_values(const sa_params *p, char *msg, size_t n);
int sa_check_params(const sa_params *p, char *msg, size_t n);
int sa_check_start(const sa_params *p, const double q[SA_NQ], char *msg, size_t n);
int sa_check_model_exchange(const sa_params *p, char *msg, size_t n);

#endif /* SOFTARM_MODEL_H */
