/*
 * model_vars.h - the model's variables, the narrow interface between the
 * physics (model.h) and the generic FMU glue (fmu_instance.h):
 *
 *   - the table of every variable (from the SOFTARM_VARIABLES X-macro of
 *     the generated vr.h, plus the independent variable time), each with its
 *     shape and, for the variables the model calculates, the getter that
 *     reads its values from an sa_point (the same getter serves values and
 *     directional derivatives);
 *   - the mapping between the glue's flat Float64 storage (index = value
 *     reference) and the model's parameters, states and inputs.
 *
 * The glue never names a particular variable; everything it needs to know
 * about one is here.  No FMI header, no mutable state.
 */
#ifndef SOFTARM_MODEL_VARS_H
#define SOFTARM_MODEL_VARS_H

#include <stddef.h>

#include "model.h"
#include "vr.h"

enum { SA_T_FLOAT64, SA_T_BOOLEAN };
enum { SA_C_PARAMETER, SA_C_INPUT, SA_C_OUTPUT, SA_C_LOCAL, SA_C_INDEPENDENT };
enum { SA_V_FIXED, SA_V_TUNABLE, SA_V_CONTINUOUS, SA_V_DISCRETE };

/* Flags of a variable. */
#define SA_VAR_STATE 1u /* the continuous states: an output whose start value
                           may be set before exiting Initialization Mode, and
                           a known of the directional derivatives */
#define SA_VAR_DEFERRED 2u /* calculated only when read (costly and seldom
                              read): the glue stores and checks it on the
                              first read after q or a parameter changed
                              (sa_compute_deferred); it depends on q and the
                              parameters only */

/* Writes the variable's size values (row-major) from pt into dst. */
typedef void (*sa_getter)(const sa_point *pt, double *dst);

typedef struct {
    const char *name;   /* FMI 3.0 name / FMI 2.0 prefix */
    unsigned vr;        /* base value reference */
    unsigned size;      /* number of elements */
    int type, causality, variability;
    unsigned cols;      /* matrix (or each matrix of a 3-D array): number of
                           columns; 0: scalar or vector */
    unsigned rows;      /* 3-D array: rows of each matrix; 0: fewer dimensions */
    unsigned flags;     /* SA_VAR_* */
    sa_getter get;      /* calculated from the model; NULL: stored as set */
} sa_var;

/* The variable whose elements include value reference vr (time at VR 0
 * included); *elem = vr - base.  NULL if none. */
const sa_var *sa_var_containing(unsigned vr, unsigned *elem);
/* The variable whose base value reference is vr (FMI 3.0 addressing). */
const sa_var *sa_var_at_base(unsigned vr);
/* Number of variables in the table and the i-th (0 <= i < count). */
size_t sa_var_count(void);
const sa_var *sa_var_at(size_t i);
/* "q_cmd[2]", "J[2,5]", "J_body[11,3,6]", "der(q[1])", "r" (1-based, FMI
 * 2.0 structured names); "?" for v = NULL. */
void sa_var_element_name(const sa_var *v, unsigned elem, char *buf, size_t n);

/* ---- storage <-> model ------------------------------------------------- */

#define SA_VR_STATES SOFTARM_VR_q        /* the SA_NQ continuous states */
#define SA_VR_INPUTS SOFTARM_VR_q_cmd    /* the SA_NQ set-points */
#define SA_VR_SATURATED SOFTARM_VR_saturated /* the SA_NQ saturation flags */

/* The parameters held in the storage. */
void sa_load_params(const double real[SOFTARM_N_FLOAT64], sa_params *p);
/* Which calculated variables sa_store_calculated stores. */
#define SA_CALC_EAGER 1u    /* those without SA_VAR_DEFERRED */
#define SA_CALC_DEFERRED 2u /* those with SA_VAR_DEFERRED */
#define SA_CALC_ALL 3u
/* 1 if v is calculated (has a getter) and in the set `which` (SA_CALC_*). */
int sa_var_calculated_in(const sa_var *v, unsigned which);
/* real[v->vr + e] = values of every Float64 variable with a getter in the
 * set `which`, from pt. */
void sa_store_calculated(const sa_point *pt, double real[SOFTARM_N_FLOAT64], unsigned which);
/* Fills the fields of pt that the SA_VAR_DEFERRED variables are read from,
 * at the states q (the other fields are left as they are). */
void sa_compute_deferred(const sa_params *p, const double q[SA_NQ], sa_point *pt);
/* The value rule of every element of the parameters, inputs and states held
 * in real (sa_check_value); 0 or 1 with the message. */
int sa_check_stored_values(const double real[SOFTARM_N_FLOAT64], char *msg, size_t n);

#endif /* SOFTARM_MODEL_VARS_H */
