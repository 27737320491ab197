/*
 * nav.h - the navigation controller of docs/model.md (tip or whole-body avoidance), no FMI.
 *
 * A C transcription of softarm_fmu/controller (core.Controller.step with
 * navigation, avoidance, redundancy and sensor), written so that every
 * floating-point operation happens in the same order as in the Python code:
 * the FMU and the Python controller give bit-identical set-points
 * (tests/test_nav_fmu.py).  Body mode (docs/body_avoidance.md, body.h) adds the
 * backbone sensor, the null-space correction and the safety layer; its numpy
 * linear algebra is replaced by small deterministic C routines, so it agrees
 * with Python to rounding (tests/test_nav_fmu_body.py).
 * No global mutable state: a nav_config (the
 * parameters, checked once) and a nav_state (the controller's memory) per
 * instance.
 */
#ifndef SOFTARMNAV_NAV_H
#define SOFTARMNAV_NAV_H

#include <stddef.h>

#include "nav_vr.h"

typedef struct {
    int kind;          /* NAV_KIND_SPHERE, NAV_KIND_RECTANGLE, NAV_KIND_BOX */
    double c[3];       /* centre */
    double radius;     /* sphere */
    double u[3], v[3]; /* rectangle: orthonormal in-plane axes */
    double h[3];       /* rectangle: half sides along u, v; box: half sides along x, y, z */
    double reach;      /* bounding radius + sensor range (cheap rejection) */
} nav_obstacle;

typedef struct {
    /* plant */
    double r, E, p0, l0, q_min[6], q_max[6];
    /* gains */
    double K_omega, K_v, c, v_d, r_gl, r_l, K_P, K_D, K_Pz, K_Dz, lambda, c_e, dt, f_min, f_max;
    double r_ref[3]; /* normalised */
    double clearance_radius;
    int field;       /* NAV_FIELD_MFI or NAV_FIELD_EFP */
    int avoidance;   /* NAV_AVOID_TIP or NAV_AVOID_BODY */
    int safety;      /* body mode: the safety layer on */
    double d_stop, k_safe; /* body mode: the safety layer's approach limit k_safe (d - d_stop) */
    double q0[6];
    int n_goals;
    double goal_pos[NAV_MAX_GOALS][3], goal_tol[NAV_MAX_GOALS];
    int n_obstacles;
    nav_obstacle obs[NAV_MAX_OBSTACLES];
    /* derived */
    double s2[6], t_lo[6], t_hi[6], c_lo[6], c_hi[6], v_reached, efp_cap;
} nav_config;

typedef struct {
    double q_cmd[6], xdot[3], z[6], qdot[6], q_T[6];
    double base_dir[2];
    double r_o[3];
    int sensed;
    int goal_index, done;
    long k; /* steps since the start */
    double goal_time[NAV_MAX_GOALS];
    /* body mode: the nearest body reading that acted in the last step (has_body 0: none) */
    int has_body;
    double body_point[3], body_s;
    int safety_active;  /* constraints the safety layer corrected in the last step */
    double body_alpha;  /* the far-field correction's limit scale of the last step (1: none needed) */
    /* nav_step's NAV_START_TOUCH: the reading that touches (obstacle row, arc length, clearance) */
    int start_obstacle;
    double start_s, start_clearance;
} nav_state;

/* nav_step results */
#define NAV_STEP_OK 0
#define NAV_START_TOUCH 1 /* body mode, first step: the start body touches an obstacle */

/* Derived values of cfg (after its fields are filled and checked). */
void nav_prepare(nav_config *cfg);
/* The start of a run: q_cmd = q0, xdot = z = 0, first goal (Controller.reset). */
void nav_reset(const nav_config *cfg, nav_state *s);
/* One control period (Controller.step) from the measured q, x_tip, J
 * (row-major 3x6) and kappa, and in body mode phi, length and J_body
 * (NAV_N_BODY x 3 x 6, row-major; ignored in tip mode); the new set-points are in
 * s->q_cmd.  NAV_STEP_OK, or NAV_START_TOUCH (Controller._check_start: the step is
 * abandoned, s->start_* name the reading). */
int nav_step(const nav_config *cfg, nav_state *s, const double q[6], const double x_tip[3],
             const double J[18], double kappa, double phi, double length, const double *J_body);
/* Obstacle.closest_point_xyz: the closest point p of o to (x, y, z); returns inside. */
int nav_closest_point(const nav_obstacle *o, double x, double y, double z, double p[3]);

#endif /* SOFTARMNAV_NAV_H */
