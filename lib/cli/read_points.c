/* MAP_POPULATE (glibc exposes it with the BSD/SVID extensions) */
#define _DEFAULT_SOURCE
#include "read_points.h"

#include <errno.h>
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <fcntl.h>
#include <unistd.h>

static int ends_with(const char *s, const char *suffix)
{
    size_t a = strlen(s), b = strlen(suffix);
    return a >= b && strcmp(s + a - b, suffix) == 0;
}

static int read_all(const char *path, char **buf, size_t *len, char *error, size_t cap)
{
    FILE *f = strcmp(path, "-") == 0 ? stdin : fopen(path, "rb");
    if (!f) {
        snprintf(error, cap, "cannot open %s: %s", path, strerror(errno));
        return 1;
    }
    /* a regular file: its size, so the buffer is allocated (and touched) once */
    struct stat st;
    size_t size = 0, capacity = 1 << 20;
    if (fstat(fileno(f), &st) == 0 && S_ISREG(st.st_mode) && st.st_size > 0 &&
        (uint64_t)st.st_size < SIZE_MAX / 4)
        capacity = (size_t)st.st_size + 1; /* + 1: the read that finds the end */
    char *data = malloc(capacity + 1);
    while (data) {
        size_t got = fread(data + size, 1, capacity - size, f);
        size += got;
        if (got == 0) break;
        if (size == capacity) {
            char *bigger = capacity > SIZE_MAX / 4 ? NULL : realloc(data, capacity * 2 + 1);
            if (!bigger) {
                free(data);
                data = NULL;
                break;
            }
            data = bigger;
            capacity *= 2;
        }
    }
    int failed = ferror(f);
    if (f != stdin) fclose(f);
    if (!data) {
        snprintf(error, cap, "out of memory reading %s", path);
        return 1;
    }
    if (failed) {
        free(data);
        snprintf(error, cap, "cannot read %s", path);
        return 1;
    }
    data[size] = '\0';
    *buf = data;
    *len = size;
    return 0;
}

#ifdef MAP_POPULATE
#define POPULATE MAP_POPULATE /* Linux: the whole file mapped at once, not a fault a page */
#else
#define POPULATE 0
#endif

/* Raw input from a regular file is mapped rather than read: its pages come
 * from the page cache, with no copy into fresh memory. Copy-on-write, so
 * a big-endian host can still swap bytes in place. Returns 1 if mapped. */
static int map_file(const char *path, char **buf, size_t *len)
{
    if (strcmp(path, "-") == 0) return 0;
    int fd = open(path, O_RDONLY);
    if (fd < 0) return 0;
    struct stat st;
    void *p = MAP_FAILED;
    if (fstat(fd, &st) == 0 && S_ISREG(st.st_mode) && st.st_size > 0 &&
        (uint64_t)st.st_size <= SIZE_MAX / 2)
        p = mmap(NULL, (size_t)st.st_size, PROT_READ | PROT_WRITE, MAP_PRIVATE | POPULATE, fd, 0);
    close(fd);
    if (p == MAP_FAILED) return 0;
    *buf = p;
    *len = (size_t)st.st_size;
    return 1;
}

static int is_little_endian(void)
{
    const uint16_t one = 1;
    return *(const uint8_t *)&one == 1;
}

static void swap_bytes(unsigned char *p, size_t count, size_t width)
{
    for (size_t i = 0; i < count; i++, p += width)
        for (size_t k = 0; k < width / 2; k++) {
            unsigned char t = p[k];
            p[k] = p[width - 1 - k];
            p[width - 1 - k] = t;
        }
}

/* Parses text with three numeric columns; separators: comma, semicolon,
 * whitespace. One leading non-numeric line is taken as a header. Columns
 * named x, y, z in the header are used wherever they are. */
static int parse_text(const char *path, char *text, points *out, char *error, size_t cap)
{
    size_t capacity = 1024, n = 0;
    double *xyz = malloc(capacity * 3 * sizeof *xyz);
    if (!xyz) {
        snprintf(error, cap, "out of memory reading %s", path);
        return 1;
    }
    int col[3] = {0, 1, 2};
    int header_seen = 0;
    size_t line_no = 0;
    char *line = text;
    while (line && *line) {
        char *next = strchr(line, '\n');
        if (next) *next++ = '\0';
        line_no++;
        char *p = line;
        while (*p == ' ' || *p == '\t' || *p == '\r') p++;
        if (*p == '\0' || *p == '#') {
            line = next;
            continue;
        }
        double v[64];
        int fields = 0, numeric = 1;
        char *field_start[64];
        while (*p && fields < 64) {
            field_start[fields] = p;
            char *end;
            errno = 0;
            v[fields] = strtod(p, &end);
            if (end == p) numeric = 0;
            while (*end && *end != ',' && *end != ';' && *end != ' ' && *end != '\t' &&
                   *end != '\r') {
                numeric = 0;
                end++;
            }
            fields++;
            p = end;
            while (*p == ',' || *p == ';' || *p == ' ' || *p == '\t' || *p == '\r') p++;
        }
        if (!numeric) {
            if (n == 0 && !header_seen) { /* header (after comments): look for x, y, z */
                header_seen = 1;
                for (int f = 0; f < fields; f++) {
                    char name[8] = {0};
                    const char *s = field_start[f];
                    if (*s == '"') s++;
                    int k = 0;
                    while (k < 7 && s[k] && s[k] != ',' && s[k] != ';' && s[k] != ' ' &&
                           s[k] != '\t' && s[k] != '"' && s[k] != '\r') {
                        name[k] = s[k];
                        k++;
                    }
                    for (int a = 0; a < 3; a++)
                        if ((name[0] == "xyz"[a] || name[0] == "XYZ"[a]) && name[1] == '\0')
                            col[a] = f;
                }
                line = next;
                continue;
            }
            snprintf(error, cap, "%s:%zu: not a line of numbers", path, line_no);
            free(xyz);
            return 1;
        }
        if (fields <= col[0] || fields <= col[1] || fields <= col[2]) {
            snprintf(error, cap, "%s:%zu: expected x y z columns, found %d field%s", path,
                     line_no, fields, fields == 1 ? "" : "s");
            free(xyz);
            return 1;
        }
        if (n == capacity) {
            double *bigger = realloc(xyz, capacity * 2 * 3 * sizeof *xyz);
            if (!bigger) {
                free(xyz);
                snprintf(error, cap, "out of memory reading %s", path);
                return 1;
            }
            xyz = bigger;
            capacity *= 2;
        }
        for (int a = 0; a < 3; a++) xyz[3 * n + a] = v[col[a]];
        n++;
        line = next;
    }
    out->data = xyz;
    out->n = n;
    out->format = POINTS_F64;
    return 0;
}

int read_points(const char *path, points_format format, points *out, char *error, size_t cap)
{
    memset(out, 0, sizeof *out);
    if (format == POINTS_AUTO) {
        if (ends_with(path, ".f32"))
            format = POINTS_F32;
        else if (ends_with(path, ".f64"))
            format = POINTS_F64;
        else
            format = POINTS_TEXT;
    }
    char *buf;
    size_t len;
    if (format != POINTS_TEXT && map_file(path, &buf, &len)) {
        out->mapped = len;
    } else if (read_all(path, &buf, &len, error, cap)) {
        return 1;
    }
    if (format == POINTS_TEXT) {
        if (memchr(buf, '\0', len)) {
            free(buf);
            snprintf(error, cap, "%s looks binary; name it .f32 / .f64 or pass --format", path);
            return 1;
        }
        int rc = parse_text(path, buf, out, error, cap);
        free(buf);
        return rc;
    }
    size_t width = format == POINTS_F32 ? 4 : 8;
    if (len % (3 * width) != 0) {
        free_points(&(points){buf, 0, format, out->mapped});
        out->mapped = 0;
        snprintf(error, cap,
                 "%s is truncated: %zu bytes is not a whole number of %zu-byte xyz triples",
                 path, len, 3 * width);
        return 1;
    }
    if (!is_little_endian()) swap_bytes((unsigned char *)buf, len / width, width);
    out->data = buf;
    out->n = len / (3 * width);
    out->format = format;
    return 0;
}

void free_points(points *p)
{
    if (p->mapped)
        munmap(p->data, p->mapped);
    else
        free(p->data);
    p->mapped = 0;
    p->data = NULL;
    p->n = 0;
}

int read_values(const char *path, points_format format, size_t n, void **values,
                points_format *read_format, char *error, size_t cap)
{
    *values = NULL;
    if (format == POINTS_AUTO)
        format = ends_with(path, ".f32") ? POINTS_F32
                 : ends_with(path, ".f64") ? POINTS_F64
                                           : POINTS_TEXT;
    char *buf;
    size_t len;
    if (read_all(path, &buf, &len, error, cap)) return 1;
    if (format != POINTS_TEXT) {
        size_t width = format == POINTS_F32 ? 4 : 8;
        if (len != n * width) {
            free(buf);
            snprintf(error, cap, "%s holds %zu bytes: %zu particles need %zu %s values (%zu bytes)",
                     path, len, n, n, width == 4 ? "float32" : "float64", n * width);
            return 1;
        }
        if (!is_little_endian()) swap_bytes((unsigned char *)buf, n, width);
        *values = buf;
        *read_format = format;
        return 0;
    }
    double *v = malloc((n ? n : 1) * sizeof *v);
    if (!v) {
        free(buf);
        snprintf(error, cap, "out of memory for %zu values of %s", n, path);
        return 1;
    }
    size_t count = 0, line = 1;
    char *p = buf, *end = buf + len;
    while (p < end) {
        char *eol = memchr(p, '\n', (size_t)(end - p));
        if (!eol) eol = end;
        *eol = '\0';
        char *q = p;
        while (*q == ' ' || *q == '\t' || *q == '\r') q++;
        if (*q) {
            char *after;
            errno = 0;
            double x = strtod(q, &after);
            while (*after == ' ' || *after == '\t' || *after == '\r' || *after == ',') after++;
            if (after == q || *after) {
                if (!(line == 1 && count == 0)) { /* a header is allowed on line 1 */
                    free(buf);
                    free(v);
                    snprintf(error, cap, "%s:%zu: '%.40s' is not one number", path, line, q);
                    return 1;
                }
            } else {
                if (count == n) {
                    free(buf);
                    free(v);
                    snprintf(error, cap, "%s holds more than the %zu values of the particles",
                             path, n);
                    return 1;
                }
                v[count++] = x;
            }
        }
        p = eol + 1;
        line++;
    }
    free(buf);
    if (count != n) {
        free(v);
        snprintf(error, cap, "%s holds %zu values, but there are %zu particles", path, count, n);
        return 1;
    }
    *values = v;
    *read_format = POINTS_F64;
    return 0;
}
