/*
 * The brute-force reference of the tests. Compiled with -ffp-contract=off
 * (see CMakeLists.txt): every distance decision is the plain double
 * expression of the neighbour definition, never a fused multiply-add.
 */
#include "test_common.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct pair_buffer {
    uint32_t *v; /* i0 j0 i1 j1 ... */
    size_t len, cap;
    int failed;
} pair_buffer;

static void push_pair(pair_buffer *b, uint32_t i, uint32_t j)
{
    if (b->len + 2 > b->cap) {
        size_t cap = b->cap ? 2 * b->cap : 4096;
        uint32_t *v = realloc(b->v, cap * sizeof *v);
        if (!v) {
            b->failed = 1;
            return;
        }
        b->v = v;
        b->cap = cap;
    }
    b->v[b->len++] = i;
    b->v[b->len++] = j;
}

static double coord(const sphnb_positions *pos, size_t i, int axis)
{
    size_t scalar = pos->type == SPHNB_FLOAT32 ? sizeof(float) : sizeof(double);
    size_t stride = pos->stride ? pos->stride : 3 * scalar;
    const char *p = (const char *)pos->data + i * stride;
    if (pos->type == SPHNB_FLOAT32) {
        float f;
        memcpy(&f, p + axis * sizeof f, sizeof f);
        return (double)f;
    }
    double d;
    memcpy(&d, p + axis * sizeof d, sizeof d);
    return d;
}

int ref_is_neighbour(double xi, double yi, double zi, double xj, double yj, double zj,
                     double r)
{
    double dx = xi - xj, dy = yi - yj, dz = zi - zj;
    double d2 = dx * dx + dy * dy + dz * dz;
    return d2 <= r * r;
}

static int cmp_u32(const void *a, const void *b)
{
    uint32_t x = *(const uint32_t *)a, y = *(const uint32_t *)b;
    return (x > y) - (x < y);
}

/* Builds the CSR lists and statistics from unordered pairs. */
static int finish(size_t n, pair_buffer *b, ref_result *out)
{
    if (b->failed) return 1;
    memset(out, 0, sizeof *out);
    out->n = n;
    out->counts = calloc(n ? n : 1, sizeof *out->counts);
    out->offsets = calloc(n + 1, sizeof *out->offsets);
    out->indices = malloc((b->len ? b->len : 1) * sizeof *out->indices);
    uint64_t *fill = calloc(n ? n : 1, sizeof *fill);
    if (!out->counts || !out->offsets || !out->indices || !fill) {
        free(fill);
        ref_free(out);
        return 1;
    }
    for (size_t k = 0; k < b->len; k++) out->counts[b->v[k]]++;
    uint64_t sum = 0;
    for (size_t i = 0; i < n; i++) {
        out->offsets[i] = sum;
        fill[i] = sum;
        sum += out->counts[i];
        if (out->counts[i] > out->max_count) out->max_count = out->counts[i];
    }
    out->offsets[n] = sum;
    for (size_t k = 0; k < b->len; k += 2) {
        uint32_t i = b->v[k], j = b->v[k + 1];
        out->indices[fill[i]++] = j;
        out->indices[fill[j]++] = i;
    }
    for (size_t i = 0; i < n; i++)
        qsort(out->indices + out->offsets[i], out->counts[i], sizeof(uint32_t), cmp_u32);
    out->pair_count = sum / 2;
    out->mean_count = n ? (double)sum / (double)n : 0.0;
    free(fill);
    return 0;
}

static int load(const sphnb_positions *pos, double **x, double **y, double **z)
{
    size_t n = pos->count;
    *x = malloc((n ? n : 1) * sizeof **x);
    *y = malloc((n ? n : 1) * sizeof **y);
    *z = malloc((n ? n : 1) * sizeof **z);
    if (!*x || !*y || !*z) return 1;
    for (size_t i = 0; i < n; i++) {
        (*x)[i] = coord(pos, i, 0);
        (*y)[i] = coord(pos, i, 1);
        (*z)[i] = coord(pos, i, 2);
    }
    return 0;
}

int ref_search_quadratic(const sphnb_positions *pos, double r, ref_result *out)
{
    double *x, *y, *z;
    size_t n = pos->count;
    pair_buffer b = {0};
    int rc = load(pos, &x, &y, &z);
    const double r2 = r * r;
    for (size_t i = 0; !rc && i < n; i++)
        for (size_t j = i + 1; j < n; j++) {
            double dx = x[i] - x[j], dy = y[i] - y[j], dz = z[i] - z[j];
            double d2 = dx * dx + dy * dy + dz * dz;
            if (d2 <= r2) push_pair(&b, (uint32_t)i, (uint32_t)j);
        }
    if (!rc) rc = finish(n, &b, out);
    free(x);
    free(y);
    free(z);
    free(b.v);
    return rc;
}

static const double *sort_x;
static int cmp_by_x(const void *a, const void *b)
{
    double u = sort_x[*(const uint32_t *)a], v = sort_x[*(const uint32_t *)b];
    return (u > v) - (u < v);
}

int ref_search_sweep(const sphnb_positions *pos, double r, ref_result *out)
{
    double *x, *y, *z;
    size_t n = pos->count;
    pair_buffer b = {0};
    uint32_t *order = malloc((n ? n : 1) * sizeof *order);
    int rc = load(pos, &x, &y, &z) || !order;
    const double r2 = r * r;
    if (!rc) {
        for (size_t i = 0; i < n; i++) order[i] = (uint32_t)i;
        sort_x = x;
        qsort(order, n, sizeof *order, cmp_by_x);
        for (size_t p = 0; p < n; p++) {
            uint32_t i = order[p];
            for (size_t q = p + 1; q < n; q++) {
                uint32_t j = order[q];
                double dx = x[i] - x[j];
                /* x[j] >= x[i], so fl(dx*dx) only grows along the row, and
                 * d2 >= fl(dx*dx): once it exceeds r2, no later j is in. */
                if (dx * dx > r2) break;
                double dy = y[i] - y[j], dz = z[i] - z[j];
                double d2 = dx * dx + dy * dy + dz * dz;
                if (d2 <= r2) push_pair(&b, i < j ? i : j, i < j ? j : i);
            }
        }
    }
    if (!rc) rc = finish(n, &b, out);
    free(order);
    free(x);
    free(y);
    free(z);
    free(b.v);
    return rc;
}

int ref_search(const sphnb_positions *pos, double r, ref_result *out)
{
    return pos->count <= 8192 ? ref_search_quadratic(pos, r, out) : ref_search_sweep(pos, r, out);
}

void ref_free(ref_result *ref)
{
    free(ref->counts);
    free(ref->offsets);
    free(ref->indices);
    memset(ref, 0, sizeof *ref);
}

/* The periodic definition of sphnb_set_periodic_box() taken literally: every
 * combination of k in {-1, 0, 1} on the periodic axes (0 on the others),
 * t = (xi - xj) + k * L, neighbour when some image has t.t <= r*r; a pair
 * once however many images are within r. */
int ref_is_periodic_neighbour(const double *pi, const double *pj, double r,
                              const double bounds[6], unsigned axes)
{
    int reach[3];
    double len[3];
    for (int a = 0; a < 3; a++) {
        reach[a] = (axes >> a & 1u) ? 1 : 0;
        len[a] = reach[a] ? bounds[2 * a + 1] - bounds[2 * a] : 0.0; /* open: bounds unused */
    }
    for (int kx = -reach[0]; kx <= reach[0]; kx++)
        for (int ky = -reach[1]; ky <= reach[1]; ky++)
            for (int kz = -reach[2]; kz <= reach[2]; kz++) {
                double tx = (pi[0] - pj[0]) + kx * len[0];
                double ty = (pi[1] - pj[1]) + ky * len[1];
                double tz = (pi[2] - pj[2]) + kz * len[2];
                if (tx * tx + ty * ty + tz * tz <= r * r) return 1;
            }
    return 0;
}

int ref_search_periodic(const sphnb_positions *pos, double r, const double bounds[6],
                        unsigned axes, ref_result *out)
{
    double *x, *y, *z;
    size_t n = pos->count;
    pair_buffer b = {0};
    int rc = load(pos, &x, &y, &z);
    if (rc == 0)
        for (size_t i = 0; i < n; i++)
            for (size_t j = i + 1; j < n; j++) {
                const double pi[3] = {x[i], y[i], z[i]}, pj[3] = {x[j], y[j], z[j]};
                if (ref_is_periodic_neighbour(pi, pj, r, bounds, axes))
                    push_pair(&b, (uint32_t)i, (uint32_t)j);
            }
    if (rc == 0) rc = finish(n, &b, out);
    free(x);
    free(y);
    free(z);
    free(b.v);
    return rc;
}
