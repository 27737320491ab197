/*
 * format.h - text helpers shared by the model's validation messages and the
 * FMU glue: numbers that read back exactly, and element names of variables.
 * No FMI, no state.
 */
#ifndef SOFTARM_FORMAT_H
#define SOFTARM_FORMAT_H

#include <stddef.h>

/* Shortest "%.15g"/"%.17g" rendering of v that reads back exactly. */
void sa_format_double(double v, char *buf, size_t n);

/* Name of one element of the variable called name, as the FMI 2.0
 * structured scalar names spell it (1-based):
 *   index1 = 0: the variable itself ("r");
 *   cols = 0:   element index1 of a vector ("q_cmd[2]", "der(q[2])");
 *   rows = 0, cols > 0: element index1 of a row-major matrix with cols
 *               columns ("J[2,5]");
 *   rows > 0, cols > 0: element index1 of a row-major 3-D array of
 *               rows x cols matrices ("J_body[11,3,6]").
 * A derivative "der(x)" names its elements "der(x[k])". */
void sa_element_name(const char *name, unsigned rows, unsigned cols, size_t index1, char *buf, size_t n);

#endif /* SOFTARM_FORMAT_H */
