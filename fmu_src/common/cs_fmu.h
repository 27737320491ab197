/*
 * cs_fmu.h - FMI-version-neutral Co-Simulation glue shared by the project's
 * Co-Simulation-only FMUs (SoftArmNav, SoftArmSupply): variable table,
 * storage by value reference, call-sequence state machine, logging, typed
 * get/set and the life cycle.  fmi2Functions.c and fmi3Functions.c of this
 * folder adapt it to the two APIs; a model supplies one constant descriptor,
 * CS_MODEL (a cs_model: its variables, start values and the hooks that load
 * and check the parameters, step and publish outputs).  Neither this file nor
 * a model's own files include an FMI header.  No global mutable state: every
 * instance owns its storage (one allocation, see cs_alloc_size).
 *
 * Value references: Float64 storage is indexed by value reference (0 = time,
 * FMI 3.0 only), Int32 by vr - vr_int32_0, Boolean by vr - vr_boolean0 (the
 * layout the Python declarations generate into each model's *_vr.h).
 */
#ifndef SOFTARM_CS_FMU_H
#define SOFTARM_CS_FMU_H

#include <stddef.h>

/* Same numbering as fmi2Status / fmi3Status. */
typedef enum { CS_OK = 0, CS_WARNING = 1, CS_DISCARD = 2, CS_ERROR = 3, CS_FATAL = 4 } cs_status;

enum {
    CS_INSTANTIATED = 1u << 0,
    CS_INIT_MODE = 1u << 1,
    CS_STEP_MODE = 1u << 2,
    CS_TERMINATED = 1u << 3,
    CS_ERROR_MODE = 1u << 4
};
#define CS_ANY_MODE 0x1Fu

#define CS_LOG_WARNING "logStatusWarning"
#define CS_LOG_ERROR "logStatusError"

enum { CS_T_FLOAT64, CS_T_INT32, CS_T_BOOLEAN };
enum { CS_C_PARAMETER, CS_C_INPUT, CS_C_OUTPUT, CS_C_LOCAL, CS_C_INDEPENDENT };

typedef struct {
    const char *name;
    unsigned vr, size, rows, cols;
    int type, causality;
} cs_var;

/* One cs_var initialiser from a row of a generated X-macro table
 * X(cident, "name", vr, size, rows, cols, TYPE, CAUSALITY, VARIABILITY). */
#define CS_VAR_ROW(cid, nm, vr, size, rows, cols, type, caus, var) {nm, vr, size, rows, cols, CS_T_##type, CS_C_##caus},

typedef struct cs_instance cs_instance;

typedef struct {
    const char *identifier; /* modelIdentifier, used in messages */
    const cs_var *vars;
    size_t n_vars;
    unsigned vr_time;
    unsigned n_float64; /* Float64 storage, time slot included */
    unsigned vr_int32_0, n_int32;
    unsigned vr_boolean0, n_boolean;
    const double *start_float64; /* n_float64 values */
    const int *start_int32;      /* n_int32 values (may be NULL when n_int32 = 0) */
    size_t data_size;            /* the model's private data (configuration, state) */
    /* After the storage got its start values (instantiation, reset): the model's data
     * from them and the outputs published.  data is zeroed before. */
    void (*reset)(cs_instance *in);
    /* ExitInitializationMode: load and check the parameters (errors through cs_fail),
     * initial state, outputs. */
    cs_status (*exit_init)(cs_instance *in, const char *fn);
    /* doStep(t, h): check t and h, step the model and publish its outputs (the glue then sets time = t + h). */
    cs_status (*do_step)(cs_instance *in, const char *fn, double t, double h);
    /* Optional set-time checks of a value about to be stored (nm: element name); NULL: none. */
    cs_status (*check_float64)(cs_instance *in, const char *fn, const cs_var *v, unsigned elem, const char *nm,
                               double x);
    cs_status (*check_int32)(cs_instance *in, const char *fn, const cs_var *v, unsigned elem, const char *nm, int x);
    /* Optional: a value other than the storage's (returns 1 and sets *x); NULL: none. */
    int (*get_float64)(const cs_instance *in, const cs_var *v, unsigned elem, double *x);
    /* Variable-type phrase for FMI 3.0's "not supported" message ("Float64, Int32 and Boolean"). */
    const char *types_phrase;
} cs_model;

/* The model's descriptor, defined by the model's own glue file. */
extern const cs_model CS_MODEL;

typedef void (*cs_emit_fn)(void *host, cs_status status, const char *category, const char *message);

struct cs_instance {
    const cs_model *model;
    int fmi_version;
    unsigned mode;
    double time;
    double *f64; /* index = value reference */
    int *i32;    /* index = vr - vr_int32_0 */
    int *b;      /* index = vr - vr_boolean0 */
    void *data;  /* the model's data_size bytes */
    const unsigned *var_of; /* 1 + index in model->vars of the variable holding each vr (0: none) */
    unsigned n_vr;          /* entries of var_of */
    cs_emit_fn emit;
    void *host;
    int log_warnings, log_errors;
    char name[128];
};

/* Bytes of one allocation holding a header of header_size bytes (the FMI wrapper,
 * which embeds the cs_instance), the storage and the model data. */
size_t cs_alloc_size(const cs_model *m, size_t header_size);
/* in lies in the zeroed block of cs_alloc_size(m, header_size) bytes starting at block. */
void cs_instance_init(cs_instance *in, const cs_model *m, void *block, size_t header_size, int fmi_version,
                      const char *name, cs_emit_fn emit, void *host);
/* Start values, mode Instantiated, time 0 (var_of is made once, by cs_instance_init). */
void cs_instance_reset(cs_instance *in);
const char *cs_mode_name(unsigned mode);

/* The variable holding scalar value reference vr (*elem = vr - base), or NULL. */
const cs_var *cs_var_containing(const cs_model *m, unsigned vr, unsigned *elem);
/* The variable whose base value reference is vr (FMI 3.0 addressing), or NULL. */
const cs_var *cs_var_at_base(const cs_model *m, unsigned vr);
/* The type of the variable holding vr (-1: none). */
int cs_type_of(const cs_model *m, unsigned vr);
/* "goal_pos[2,3]", "q0[1]", "K_v" (1-based, FMI 2.0 structured names) */
void cs_element_name(const cs_var *v, unsigned elem, char *buf, size_t n);

cs_status cs_fail(cs_instance *in, const char *fmt, ...);
void cs_warn(cs_instance *in, const char *fmt, ...);
/* 1 if the mode is in mask; else logs the illegal call, moves to Error, 0. */
int cs_allowed(cs_instance *in, unsigned mask, const char *fn);
cs_status cs_set_debug_logging(cs_instance *in, int on, size_t n, const char *const categories[]);

cs_status cs_enter_init(cs_instance *in, const char *fn, double start_time);
cs_status cs_exit_init(cs_instance *in, const char *fn);
cs_status cs_do_step(cs_instance *in, const char *fn, double t, double h);
cs_status cs_terminate(cs_instance *in, const char *fn);

/* Scalar access by value reference; errors are logged and move to Error. */
cs_status cs_get_float64(cs_instance *in, const char *fn, unsigned vr, double *v);
cs_status cs_set_float64(cs_instance *in, const char *fn, unsigned vr, double v);
cs_status cs_get_int32(cs_instance *in, const char *fn, unsigned vr, int *v);
cs_status cs_set_int32(cs_instance *in, const char *fn, unsigned vr, int v);
cs_status cs_get_boolean(cs_instance *in, const char *fn, unsigned vr, int *v);
cs_status cs_set_boolean(cs_instance *in, const char *fn, unsigned vr, int v);

#endif /* SOFTARM_CS_FMU_H */
