/*
 * supply_fmu.h - SoftArmSupply's part of the Co-Simulation glue: its CS_MODEL
 * descriptor (variable table from SUP_VARIABLES in supply_vr.h), parameter
 * checks, the step and the outputs.  The FMI-version-neutral glue is
 * fmu_src/common/cs_fmu.c, the FMI 2.0 / 3.0 adapters
 * fmu_src/common/fmi{2,3}Functions.c.  No FMI header, no global mutable state.
 */
#ifndef SOFTARMSUPPLY_FMU_H
#define SOFTARMSUPPLY_FMU_H

#include "cs_fmu.h"
#include "supply.h"
#include "supply_vr.h"

/* The model data of an instance (cs_instance.data). */
typedef struct {
    sup_config cfg;
    sup_state st;
} sup_data;

#endif /* SOFTARMSUPPLY_FMU_H */
