/*
 * nav_fmu.h - SoftArmNav's part of the Co-Simulation glue: its CS_MODEL
 * descriptor (variable table from the NAV_VARIABLES X-macro in nav_vr.h,
 * start values), parameter checks, the step and the outputs.  The
 * FMI-version-neutral glue (storage by value reference, call sequence,
 * logging) is fmu_src/common/cs_fmu.c, the FMI 2.0 / 3.0 adapters
 * fmu_src/common/fmi{2,3}Functions.c.  No FMI header, no global mutable state.
 */
#ifndef SOFTARMNAV_FMU_H
#define SOFTARMNAV_FMU_H

#include "cs_fmu.h"
#include "nav.h"
#include "nav_vr.h"

/* The model data of an instance (cs_instance.data). */
typedef struct {
    nav_config cfg;
    nav_state st;
} nav_data;

#endif /* SOFTARMNAV_FMU_H */
