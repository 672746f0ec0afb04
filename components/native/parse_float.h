/* Text to double with the grammar of Python's float() on ASCII text, so that the native
 * cores accept and reject the same parameter texts as the Python models (fault lists,
 * waypoints). Used by components/sensor and components/trajectory. C99, libc only. */
#ifndef SENSOR_PARSE_FLOAT_H
#define SENSOR_PARSE_FLOAT_H

#include <stddef.h>

/* is c a separator of Python's str.split() / re's \s (ASCII part: \t\n\v\f\r, \x1c-\x1f, space) */
int parse_is_space(char c);

/* parse text[0..len) as Python's float() does (surrounding whitespace, sign, digits with
 * single underscores between digits, '.', exponent, inf/infinity/nan in any case);
 * 0 and *out on success, nonzero if Python's float() would raise ValueError */
int parse_python_float(const char *text, size_t len, double *out);

#endif
