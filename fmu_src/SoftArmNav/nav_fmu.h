/*
 * nav_fmu.h - the FMI-version-neutral glue of the SoftArmNav FMU: variable
 * table (from the NAV_VARIABLES X-macro in nav_vr.h), storage by value
 * reference, call-sequence state machine, logging, parameter checks and the
 * co-simulation step.  fmi2Functions.c and fmi3Functions.c adapt it to the
 * two APIs; neither this file nor nav.c includes an FMI header.
 * No global mutable state.
 */
#ifndef SOFTARMNAV_FMU_H
#define SOFTARMNAV_FMU_H

#include <stddef.h>

#include "nav.h"
#include "nav_vr.h"

/* Same numbering as fmi2Status / fmi3Status. */
typedef enum { NAV_OK = 0, NAV_WARNING = 1, NAV_DISCARD = 2, NAV_ERROR = 3, NAV_FATAL = 4 } nav_status;

enum {
    NAV_INSTANTIATED = 1u << 0,
    NAV_INIT_MODE = 1u << 1,
    NAV_STEP_MODE = 1u << 2,
    NAV_TERMINATED = 1u << 3,
    NAV_ERROR_MODE = 1u << 4
};
#define NAV_ANY_MODE 0x1Fu

#define NAV_LOG_WARNING "logStatusWarning"
#define NAV_LOG_ERROR "logStatusError"

enum { NAV_T_FLOAT64, NAV_T_INT32, NAV_T_BOOLEAN };
enum { NAV_C_PARAMETER, NAV_C_INPUT, NAV_C_OUTPUT, NAV_C_INDEPENDENT };

typedef struct {
    const char *name;
    unsigned vr, size, rows, cols;
    int type, causality;
} nav_var;

/* The variable holding scalar value reference vr (*elem = vr - base), or NULL. */
const nav_var *nav_var_containing(unsigned vr, unsigned *elem);
/* The variable whose base value reference is vr (FMI 3.0 addressing), or NULL. */
const nav_var *nav_var_at_base(unsigned vr);

typedef void (*nav_emit_fn)(void *host, nav_status status, const char *category, const char *message);

typedef struct {
    int fmi_version;
    unsigned mode;
    double time;
    double f64[NAV_N_FLOAT64]; /* index = value reference */
    int i32[NAV_N_INT32];      /* index = vr - NAV_VR_INT32_0 */
    int b[NAV_N_BOOLEAN];      /* index = vr - NAV_VR_BOOLEAN0 */
    nav_config cfg;
    nav_state st;
    nav_emit_fn emit;
    void *host;
    int log_warnings, log_errors;
    char name[128];
} nav_instance;

void nav_instance_init(nav_instance *in, int fmi_version, const char *name, nav_emit_fn emit, void *host);
/* Start values, mode Instantiated, time 0. */
void nav_instance_reset(nav_instance *in);
const char *nav_mode_name(unsigned mode);

nav_status nav_fail(nav_instance *in, const char *fmt, ...);
/* 1 if the mode is in mask; else logs the illegal call, moves to Error, 0. */
int nav_allowed(nav_instance *in, unsigned mask, const char *fn);
nav_status nav_set_debug_logging(nav_instance *in, int on, size_t n, const char *const categories[]);

nav_status nav_enter_init(nav_instance *in, const char *fn, double start_time);
nav_status nav_exit_init(nav_instance *in, const char *fn);
nav_status nav_do_step(nav_instance *in, const char *fn, double t, double h);
nav_status nav_terminate(nav_instance *in, const char *fn);

/* Scalar access by value reference; errors are logged and move to Error. */
nav_status nav_get_float64(nav_instance *in, const char *fn, unsigned vr, double *v);
nav_status nav_set_float64(nav_instance *in, const char *fn, unsigned vr, double v);
nav_status nav_get_int32(nav_instance *in, const char *fn, unsigned vr, int *v);
nav_status nav_set_int32(nav_instance *in, const char *fn, unsigned vr, int v);
nav_status nav_get_boolean(nav_instance *in, const char *fn, unsigned vr, int *v);
nav_status nav_set_boolean(nav_instance *in, const char *fn, unsigned vr, int v);
/* The type of the variable holding vr (-1: none), for the FMI 2.0 type checks. */
int nav_type_of(unsigned vr);

#endif /* SOFTARMNAV_FMU_H */
