/*
 * compare_result: the error of a neighbour search against the exact
 * reference, for bench/run_benchmarks.py.
 *
 *   compare_result REF_COUNTS TEST_COUNTS [REF_PAIRS TEST_PAIRS]
 *
 * Counts files hold N uint32 (native byte order); pairs files hold uint32
 * i, j with i < j, sorted by i then j (sphnb's order; the peers' programs
 * sort theirs before writing). The pairs are merged in one streaming pass.
 * Prints one JSON line: particles with a wrong count, the largest count
 * error, the sum of count differences, and with pairs the missed and extra
 * pairs.
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#define CHUNK 65536

typedef struct reader {
    FILE *f;
    uint32_t buf[2 * CHUNK];
    size_t have, at;
} reader;

/* Next pair as the key i * 2^32 + j (keys ascend in the files' order). */
static int next(reader *r, uint64_t *key)
{
    if (r->at == r->have) {
        r->have = fread(r->buf, 2 * sizeof(uint32_t), CHUNK, r->f);
        r->at = 0;
        if (r->have == 0) return 0;
    }
    *key = ((uint64_t)r->buf[2 * r->at] << 32) | r->buf[2 * r->at + 1];
    r->at++;
    return 1;
}

static uint32_t *read_counts(const char *path, size_t *n)
{
    FILE *f = fopen(path, "rb");
    if (!f) return NULL;
    fseek(f, 0, SEEK_END);
    long bytes = ftell(f);
    fseek(f, 0, SEEK_SET);
    *n = (size_t)bytes / sizeof(uint32_t);
    uint32_t *c = malloc(*n * sizeof *c + 1);
    if (c && fread(c, sizeof *c, *n, f) != *n) {
        free(c);
        c = NULL;
    }
    fclose(f);
    return c;
}

int main(int argc, char **argv)
{
    if (argc != 3 && argc != 5) {
        fprintf(stderr, "usage: compare_result REF_COUNTS TEST_COUNTS [REF_PAIRS TEST_PAIRS]\n");
        return 2;
    }
    size_t n_ref, n_test;
    uint32_t *ref = read_counts(argv[1], &n_ref), *test = read_counts(argv[2], &n_test);
    if (!ref || !test || n_ref != n_test) {
        fprintf(stderr, "compare_result: cannot read the counts or their sizes differ\n");
        return 1;
    }
    uint64_t wrong = 0, max_err = 0;
    int64_t sum_diff = 0;
    for (size_t i = 0; i < n_ref; i++) {
        int64_t d = (int64_t)test[i] - (int64_t)ref[i];
        uint64_t a = (uint64_t)(d < 0 ? -d : d);
        wrong += a != 0;
        if (a > max_err) max_err = a;
        sum_diff += d;
    }
    printf("{\"n\":%zu,\"wrong_count_particles\":%llu,\"max_count_error\":%llu,"
           "\"count_sum_difference\":%lld",
           n_ref, (unsigned long long)wrong, (unsigned long long)max_err, (long long)sum_diff);
    if (argc == 5) {
        static reader a, b;
        a.f = fopen(argv[3], "rb");
        b.f = fopen(argv[4], "rb");
        if (!a.f || !b.f) {
            fprintf(stderr, "\ncompare_result: cannot open the pairs files\n");
            return 1;
        }
        uint64_t ka = 0, kb = 0, missed = 0, extra = 0;
        int ha = next(&a, &ka), hb = next(&b, &kb);
        while (ha && hb) {
            if (ka == kb) {
                ha = next(&a, &ka);
                hb = next(&b, &kb);
            } else if (ka < kb) {
                missed++;
                ha = next(&a, &ka);
            } else {
                extra++;
                hb = next(&b, &kb);
            }
        }
        for (; ha; ha = next(&a, &ka)) missed++;
        for (; hb; hb = next(&b, &kb)) extra++;
        fclose(a.f);
        fclose(b.f);
        printf(",\"missed_pairs\":%llu,\"extra_pairs\":%llu",
               (unsigned long long)missed, (unsigned long long)extra);
    }
    printf("}\n");
    free(ref);
    free(test);
    return 0;
}
