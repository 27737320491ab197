/*
 * format.c - text helpers (see format.h).
 */
#include "format.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

void sa_format_double(double v, char *buf, size_t n)
{
    if (n == 0)
        return;
    snprintf(buf, n, "%.15g", v);
    if (isfinite(v) && strtod(buf, NULL) != v)
        snprintf(buf, n, "%.17g", v);
}

void sa_element_name(const char *name, unsigned rows, unsigned cols, size_t index1, char *buf, size_t n)
{
    const size_t len = name ? strlen(name) : 0;
    char index[48];
    if (n == 0)
        return;
    if (!name) {
        snprintf(buf, n, "?");
        return;
    }
    if (index1 == 0) {
        snprintf(buf, n, "%s", name);
        return;
    }
    if (rows > 0 && cols > 0)
        snprintf(index, sizeof index, "[%u,%u,%u]", (unsigned)((index1 - 1) / ((size_t)rows * cols) + 1),
                 (unsigned)((index1 - 1) / cols % rows + 1), (unsigned)((index1 - 1) % cols + 1));
    else if (cols > 0)
        snprintf(index, sizeof index, "[%u,%u]", (unsigned)((index1 - 1) / cols + 1),
                 (unsigned)((index1 - 1) % cols + 1));
    else
        snprintf(index, sizeof index, "[%u]", (unsigned)index1);
    if (len > 5 && strncmp(name, "der(", 4) == 0 && name[len - 1] == ')')
        snprintf(buf, n, "der(%.*s%s)", (int)(len - 5), name + 4, index);
    else
        snprintf(buf, n, "%s%s", name, index);
}
