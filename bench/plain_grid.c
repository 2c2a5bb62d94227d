/*
 * plain_grid: the baseline the CPU backend is measured against. What a
 * solver typically starts with: single-threaded, float distances (d2 < r2 in
 * float, so pairs at r can be missed), a dense uniform grid of cell r over the
 * bounding box, counting sort by cell, half stencil. Not part of the library.
 *
 *   plain_grid R INPUT.f32   -> one JSON line {"n","pairs","seconds"}
 *
 * seconds covers the search alone, as sphnb-search reports it.
 */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

#include "bench_timing.h"

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: plain_grid R INPUT.f32\n");
        return 2;
    }
    float r = strtof(argv[1], NULL);
    FILE *f = fopen(argv[2], "rb");
    if (!f || !(r > 0)) {
        fprintf(stderr, "plain_grid: cannot read %s or bad radius\n", argv[2]);
        return 1;
    }
    fseek(f, 0, SEEK_END);
    long bytes = ftell(f);
    fseek(f, 0, SEEK_SET);
    size_t n = (size_t)bytes / 12;
    float *p = malloc((size_t)bytes);
    if (!p || fread(p, 12, n, f) != n) return 1;
    fclose(f);

    double t0 = now();
    float lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
    for (size_t i = 0; i < n; i++)
        for (int a = 0; a < 3; a++) {
            lo[a] = fminf(lo[a], p[3 * i + a]);
            hi[a] = fmaxf(hi[a], p[3 * i + a]);
        }
    int dim[3];
    for (int a = 0; a < 3; a++) dim[a] = (int)((hi[a] - lo[a]) / r) + 1;
    size_t cells = (size_t)dim[0] * dim[1] * dim[2];
    uint32_t *cell = malloc(n * sizeof *cell), *start = calloc(cells + 1, sizeof *start);
    uint32_t *order = malloc(n * sizeof *order);
    float *s = malloc(n * 3 * sizeof *s);
    for (size_t i = 0; i < n; i++) {
        int c[3];
        for (int a = 0; a < 3; a++) {
            c[a] = (int)((p[3 * i + a] - lo[a]) / r);
            if (c[a] >= dim[a]) c[a] = dim[a] - 1;
        }
        cell[i] = (uint32_t)(c[0] + (size_t)dim[0] * (c[1] + (size_t)dim[1] * c[2]));
        start[cell[i] + 1]++;
    }
    for (size_t c = 0; c < cells; c++) start[c + 1] += start[c];
    uint32_t *fill = malloc((cells + 1) * sizeof *fill);
    for (size_t c = 0; c <= cells; c++) fill[c] = start[c];
    for (size_t i = 0; i < n; i++) order[fill[cell[i]]++] = (uint32_t)i;
    for (size_t k = 0; k < n; k++)
        for (int a = 0; a < 3; a++) s[3 * k + a] = p[3 * order[k] + a];
    float r2 = r * r;
    uint64_t pairs = 0;
    size_t cap = (size_t)16 * n + 1024, used = 0; /* ~ a fluid block at r = 2 spacings */
    uint32_t *out = malloc(cap * 2 * sizeof *out);
    for (int z = 0; z < dim[2]; z++)
        for (int y = 0; y < dim[1]; y++)
            for (int x = 0; x < dim[0]; x++) {
                size_t c = x + (size_t)dim[0] * (y + (size_t)dim[1] * z);
                if (start[c] == start[c + 1]) continue;
                for (int dz = 0; dz <= 1; dz++)
                    for (int dy = dz ? -1 : 0; dy <= 1; dy++)
                        for (int dx = (dz || dy) ? -1 : 0; dx <= 1; dx++) {
                            int X = x + dx, Y = y + dy, Z = z + dz;
                            if (X < 0 || Y < 0 || X >= dim[0] || Y >= dim[1] || Z >= dim[2]) continue;
                            size_t d = X + (size_t)dim[0] * (Y + (size_t)dim[1] * Z);
                            for (uint32_t a = start[c]; a < start[c + 1]; a++) {
                                const float ax = s[3 * a], ay = s[3 * a + 1], az = s[3 * a + 2];
                                for (uint32_t b = d == c ? a + 1 : start[d]; b < start[d + 1]; b++) {
                                    float ex = ax - s[3 * b], ey = ay - s[3 * b + 1], ez = az - s[3 * b + 2];
                                    if (ex * ex + ey * ey + ez * ez < r2) {
                                        if (used == cap) {
                                            cap *= 2;
                                            out = realloc(out, cap * 2 * sizeof *out);
                                        }
                                        out[2 * used] = order[a];
                                        out[2 * used + 1] = order[b];
                                        used++;
                                    }
                                }
                            }
                        }
            }
    pairs = used;
    double seconds = now() - t0;
    printf("{\"n\":%zu,\"pairs\":%llu,\"seconds\":%.6f}\n", n, (unsigned long long)pairs, seconds);
    free(out);
    free(p);
    free(cell);
    free(start);
    free(fill);
    free(order);
    free(s);
    return 0;
}
