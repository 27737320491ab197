/*
 * fmi2_log.h - the FMI 2.0 logger call of every FMU of the project.
 *
 * An FMI 2.0 importer treats the message as a printf format (FMI 2.0,
 * section 2.1.5), so a '%' in a message (a variable name, a value printed
 * by the model) is doubled before the callback sees it.  The plant
 * (fmu_src/SoftArm) and the Co-Simulation-only FMUs (fmu_src/common) call
 * this one function; the build ships this header in each FMU's sources/.
 */
#ifndef SOFTARM_FMI2_LOG_H
#define SOFTARM_FMI2_LOG_H

#include <stddef.h>

#include "fmi2Functions.h"

/* Send message to logger (if any) with every '%' doubled; a message longer
 * than the buffer is cut (at about 1 kB, far above any message the models write). */
static inline void fmi2_log_escaped(fmi2CallbackLogger logger, fmi2ComponentEnvironment env,
                                    fmi2String instance_name, fmi2Status status,
                                    fmi2String category, const char *message)
{
    char buf[2100];
    size_t i = 0;
    if (!logger)
        return;
    for (; *message && i + 2 < sizeof buf; ++message) {
        if (*message == '%')
            buf[i++] = '%';
        buf[i++] = *message;
    }
    buf[i] = '\0';
    logger(env, instance_name, status, category, buf);
}

#endif /* SOFTARM_FMI2_LOG_H */
