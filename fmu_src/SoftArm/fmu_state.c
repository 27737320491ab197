/*
 * fmu_state.c - the pointer-free FMU state of the generic glue (see
 * fmu_instance.h): get/set, the checks a state passes before it is used,
 * serialisation.  No FMI header is included here.
 *
 * The state is the sa_snapshot struct; its serialised form is the same
 * bytes.  The instance's configuration (FMI version, interface type,
 * eventModeUsed) is recorded in it and must match the receiving instance;
 * it is never restored (it is fixed at instantiation).
 */
#include "fmu_instance.h"

#include <math.h>
#include <string.h>

void sa_snapshot_take(const sa_instance *in, sa_snapshot *dst)
{
    memcpy(dst, &in->s, sizeof *dst);
}

static int single_mode(uint32_t m) { return m != 0 && (m & (m - 1)) == 0 && (m & ~SA_ANY_MODE) == 0; }

static const char *yes_no(uint32_t b) { return b ? "true" : "false"; }

sa_status sa_snapshot_check(sa_instance *in, const char *fn, const sa_snapshot *s)
{
    sa_params p;
    char msg[512];
    size_t j;
    if (!s)
        return sa_fail(in, "%s: FMU state = NULL", fn);
    if (s->magic != SA_STATE_MAGIC || s->version != SA_STATE_VERSION || s->size != sizeof(sa_snapshot))
        return sa_fail(in, "%s: not a SoftArm FMU state (magic 0x%08lx, version %lu, size %lu; expected "
                       "0x%08lx, %lu, %lu)", fn, (unsigned long)s->magic, (unsigned long)s->version,
                       (unsigned long)s->size, (unsigned long)SA_STATE_MAGIC,
                       (unsigned long)SA_STATE_VERSION, (unsigned long)sizeof(sa_snapshot));
    if (s->fmi_version != (uint32_t)in->cfg.fmi_version)
        return sa_fail(in, "%s: FMU state of an FMI %lu instance given to an FMI %d instance", fn,
                       (unsigned long)s->fmi_version, in->cfg.fmi_version);
    if (s->interface_type != (uint32_t)in->cfg.type)
        return sa_fail(in, "%s: FMU state of a %s instance given to a %s instance", fn,
                       sa_interface_name(s->interface_type), sa_interface_name(in->cfg.type));
    if (!single_mode(s->mode) || s->event_mode_used > 1 || (s->valid & ~(uint32_t)SA_VALID_ALL) != 0
        || s->stepped > 1
        || s->reserved != 0 || !isfinite(s->time))
        return sa_fail(in, "%s: corrupted FMU state (bad mode or flags)", fn);
    if (s->event_mode_used != (uint32_t)in->cfg.event_mode_used)
        return sa_fail(in, "%s: FMU state of an instance instantiated with eventModeUsed = %s given to an "
                       "instance instantiated with eventModeUsed = %s (the configuration of an instance "
                       "is not part of its state)", fn, yes_no(s->event_mode_used),
                       yes_no((uint32_t)in->cfg.event_mode_used));
    for (j = 0; j < SOFTARM_N_BOOLEAN; ++j)
        if (s->boolean[j] > 1)
            return sa_fail(in, "%s: corrupted FMU state (Boolean value %lu)", fn, (unsigned long)s->boolean[j]);
    if (sa_check_stored_values(s->real, msg, sizeof msg))
        return sa_fail(in, "%s: corrupted FMU state: %s", fn, msg);
    if (!(s->mode & (SA_INSTANTIATED | SA_INIT_MODE | SA_ERROR_MODE))) {
        sa_load(s, &p, NULL, NULL);
        if (sa_check_params(&p, msg, sizeof msg)
            || (in->cfg.type == SA_MODEL_EXCHANGE && sa_check_model_exchange(&p, msg, sizeof msg)))
            return sa_fail(in, "%s: corrupted FMU state: %s", fn, msg);
    }
    return SA_OK;
}

void sa_snapshot_restore(sa_instance *in, const sa_snapshot *s)
{
    memcpy(&in->s, s, sizeof in->s);
    /* the configuration is the receiver's (sa_snapshot_check: they agree) */
    in->s.fmi_version = (uint32_t)in->cfg.fmi_version;
    in->s.interface_type = (uint32_t)in->cfg.type;
    in->s.event_mode_used = (uint32_t)in->cfg.event_mode_used;
    in->s.valid = 0; /* recompute cached outputs from the restored state */
    sa_log_event(in, "FMU state restored: t = %g, %s", in->s.time, sa_mode_name(in->s.mode));
}

/* *slot: an existing state of this FMU to overwrite, or NULL for a new one
 * (allocated with alloc); *dst: where to write. */
static sa_status snapshot_slot(sa_instance *in, const char *fn, void *slot, sa_alloc_fn alloc, void *ctx,
                               sa_snapshot **dst)
{
    sa_snapshot *s = (sa_snapshot *)slot;
    if (s) {
        if (s->magic != SA_STATE_MAGIC)
            return sa_fail(in, "%s: the FMU state to overwrite is not a state returned by this FMU", fn);
    } else {
        s = (sa_snapshot *)alloc(ctx, sizeof *s);
        if (!s)
            return sa_fail(in, "%s: out of memory", fn);
    }
    *dst = s;
    return SA_OK;
}

sa_status sa_state_get(sa_instance *in, const char *fn, void **state, sa_alloc_fn alloc, void *ctx)
{
    sa_snapshot *s = NULL;
    if (snapshot_slot(in, fn, *state, alloc, ctx, &s) != SA_OK)
        return SA_ERROR;
    sa_snapshot_take(in, s);
    *state = s;
    return SA_OK;
}

sa_status sa_state_set(sa_instance *in, const char *fn, const void *state)
{
    if (sa_snapshot_check(in, fn, (const sa_snapshot *)state) != SA_OK)
        return SA_ERROR;
    sa_snapshot_restore(in, (const sa_snapshot *)state);
    return SA_OK;
}

void sa_state_free(void **state, sa_free_fn release, void *ctx)
{
    if (*state) {
        ((sa_snapshot *)*state)->magic = 0;
        release(ctx, *state);
        *state = NULL;
    }
}

sa_status sa_state_deserialize(sa_instance *in, const char *fn, const unsigned char *bytes, size_t size,
                               void **state, sa_alloc_fn alloc, void *ctx)
{
    sa_snapshot tmp, *s = NULL;
    if (sa_deserialize(in, fn, bytes, size, &tmp) != SA_OK
        || snapshot_slot(in, fn, *state, alloc, ctx, &s) != SA_OK)
        return SA_ERROR;
    memcpy(s, &tmp, sizeof tmp);
    *state = s;
    return SA_OK;
}

size_t sa_serialized_size(void) { return sizeof(sa_snapshot); }

sa_status sa_serialize(sa_instance *in, const char *fn, const sa_snapshot *s, unsigned char *bytes,
                       size_t size)
{
    if (!bytes)
        return sa_fail(in, "%s: serializedState = NULL", fn);
    if (size != sizeof(sa_snapshot))
        return sa_fail(in, "%s: size = %lu, expected %lu (from SerializedFMUstateSize)", fn,
                       (unsigned long)size, (unsigned long)sizeof(sa_snapshot));
    if (sa_snapshot_check(in, fn, s) != SA_OK)
        return SA_ERROR;
    memcpy(bytes, s, sizeof *s);
    return SA_OK;
}

sa_status sa_deserialize(sa_instance *in, const char *fn, const unsigned char *bytes, size_t size,
                         sa_snapshot *dst)
{
    sa_snapshot tmp;
    if (!bytes)
        return sa_fail(in, "%s: serializedState = NULL", fn);
    if (size != sizeof(sa_snapshot))
        return sa_fail(in, "%s: size = %lu, but a serialised SoftArm state has %lu bytes", fn,
                       (unsigned long)size, (unsigned long)sizeof(sa_snapshot));
    memcpy(&tmp, bytes, sizeof tmp);
    if (sa_snapshot_check(in, fn, &tmp) != SA_OK)
        return SA_ERROR;
    memcpy(dst, &tmp, sizeof tmp);
    return SA_OK;
}
