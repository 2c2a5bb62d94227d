/* Reading particle positions for sphnb-search: raw little-endian xyz triples
 * (float32 or float64), or text (CSV or whitespace separated) with x y z
 * columns and an optional header line. */
#ifndef SPHNB_READ_POINTS_H
#define SPHNB_READ_POINTS_H

#include <stddef.h>

typedef enum points_format { POINTS_AUTO, POINTS_F32, POINTS_F64, POINTS_TEXT } points_format;

typedef struct points {
    void *data;        /* float[3*n] for F32, double[3*n] otherwise */
    size_t n;
    points_format format; /* what was read: F32, F64 (text reads as F64) */
    size_t mapped;     /* bytes mapped from the file (raw input), 0: data is malloc'ed */
} points;

/* Reads `path`. On failure returns non-zero and writes a one-line reason
 * into `error` (capacity `cap`). */
int read_points(const char *path, points_format format, points *out, char *error, size_t cap);

void free_points(points *p);

/* Reads `n` scalars (one per particle: smoothing lengths) from `path` in
 * `format` (POINTS_AUTO: from the name, as read_points): raw little-endian
 * float32 / float64, or text with one number per line (an optional header
 * line). *values is float[n] for F32, double[n] otherwise, malloc'ed, and
 * *read_format what was read. Non-zero with a reason on failure, a count
 * other than n included. */
int read_values(const char *path, points_format format, size_t n, void **values,
                points_format *read_format, char *error, size_t cap);

#endif
