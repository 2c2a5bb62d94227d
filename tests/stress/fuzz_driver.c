/*
 * Standalone driver of fuzz_search.c for compilers without libFuzzer:
 *
 *   fuzz_driver [--seconds S] [--seed N] [--save DIR] CORPUS_DIR...
 *
 * Replays every file of the corpus folders, then mutates random corpus
 * entries (bit flips, interesting doubles and int16s, byte runs inserted,
 * erased or duplicated, splices of two entries, header tweaks) for S seconds
 * (default 20), calling LLVMFuzzerTestOneInput on each. A failed check
 * aborts; the SIGABRT/SIGSEGV handler first writes the input to
 * DIR/crash-<seed>-<iteration> (DIR default ".") so it can be replayed and
 * added to the corpus. No coverage feedback: it is a bounded random search
 * around the corpus, meant for CI; scripts/fuzz.sh runs libFuzzer.
 */
#include <dirent.h>
#include <fcntl.h>
#include <float.h>
#include <math.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

#define MAX_INPUT (64 * 1024)

typedef struct entry {
    uint8_t *data;
    size_t size;
} entry;

static entry *corpus;
static size_t corpus_n, corpus_cap;
static uint8_t current[MAX_INPUT];
static size_t current_size;
static char crash_path[4096];

static void on_crash(int sig)
{
    int fd = open(crash_path, O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
        ssize_t w = write(fd, current, current_size);
        (void)w;
        close(fd);
    }
    const char msg[] = "fuzz_driver: failing input written to ";
    ssize_t w = write(2, msg, sizeof msg - 1);
    w = write(2, crash_path, strlen(crash_path));
    w = write(2, "\n", 1);
    (void)w;
    signal(sig, SIG_DFL);
    raise(sig);
}

static uint64_t state = 0x5eed;
static uint64_t next(void)
{
    uint64_t z = (state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}

static void add_entry(const uint8_t *d, size_t n)
{
    if (corpus_n == corpus_cap) {
        corpus_cap = corpus_cap ? 2 * corpus_cap : 64;
        corpus = realloc(corpus, corpus_cap * sizeof *corpus);
        if (!corpus) abort();
    }
    corpus[corpus_n].data = malloc(n ? n : 1);
    if (!corpus[corpus_n].data) abort();
    memcpy(corpus[corpus_n].data, d, n);
    corpus[corpus_n++].size = n;
}

static void run_current(void) { LLVMFuzzerTestOneInput(current, current_size); }

static void load_dir(const char *dir)
{
    DIR *d = opendir(dir);
    if (!d) {
        fprintf(stderr, "fuzz_driver: cannot open corpus %s\n", dir);
        exit(2);
    }
    struct dirent *e;
    while ((e = readdir(d))) {
        if (e->d_name[0] == '.') continue;
        char path[4096];
        snprintf(path, sizeof path, "%s/%s", dir, e->d_name);
        FILE *f = fopen(path, "rb");
        if (!f) continue;
        size_t n = fread(current, 1, MAX_INPUT, f);
        fclose(f);
        current_size = n;
        snprintf(crash_path, sizeof crash_path, "%s", path); /* replay: the file itself */
        run_current();
        add_entry(current, n);
    }
    closedir(d);
}

static void mutate(void)
{
    entry *e = &corpus[next() % corpus_n];
    memcpy(current, e->data, e->size);
    current_size = e->size;
    int steps = 1 + (int)(next() % 4);
    for (int s = 0; s < steps; s++) {
        size_t n = current_size;
        switch (next() % 9) {
        case 0: /* bit flip */
            if (n) current[next() % n] ^= (uint8_t)(1u << (next() % 8));
            break;
        case 1: /* random byte */
            if (n) current[next() % n] = (uint8_t)next();
            break;
        case 2: { /* interesting double */
            static const double v[] = {0.0, -0.0, 1.0, -1.0, NAN, INFINITY, -INFINITY, DBL_MIN,
                                       DBL_MAX, 0x1p-1074, 1e-30, 1e30, 1e15, 0.1, 1e9 + 0.5};
            if (n >= 8) {
                size_t at = next() % (n - 7);
                memcpy(current + at, &v[next() % (sizeof v / sizeof v[0])], 8);
            }
            break;
        }
        case 3: { /* interesting int16 (lattice coordinates) */
            static const int16_t v[] = {0, 1, -1, 16, 32767, -32768, 255, 256};
            if (n >= 2) {
                size_t at = next() % (n - 1);
                memcpy(current + at, &v[next() % 8], 2);
            }
            break;
        }
        case 4: /* header byte */
            if (n >= 12) current[next() % 12] = (uint8_t)next();
            break;
        case 5: { /* duplicate a run (coincident points, repeated rows) */
            if (!n) break;
            size_t len = 1 + next() % (n < 48 ? n : 48), from = next() % (n - len + 1);
            if (n + len > MAX_INPUT) break;
            size_t to = next() % (n + 1);
            uint8_t tmp[48];
            memcpy(tmp, current + from, len);
            memmove(current + to + len, current + to, n - to);
            memcpy(current + to, tmp, len);
            current_size += len;
            break;
        }
        case 6: { /* erase a run */
            if (n <= 12) break;
            size_t len = 1 + next() % (n - 12 < 64 ? n - 12 : 64);
            size_t at = 12 + next() % (n - 12 - len + 1);
            memmove(current + at, current + at + len, n - at - len);
            current_size -= len;
            break;
        }
        case 7: { /* splice with another entry */
            entry *o = &corpus[next() % corpus_n];
            if (o->size <= 12) break;
            size_t keep = n ? next() % n : 0;
            size_t take = o->size - 12;
            if (keep + take > MAX_INPUT) take = MAX_INPUT - keep;
            memcpy(current + keep, o->data + 12, take);
            current_size = keep + take;
            break;
        }
        default: { /* random bytes appended (more points) */
            size_t len = 1 + next() % 96;
            if (n + len > MAX_INPUT) break;
            for (size_t k = 0; k < len; k++) current[n + k] = (uint8_t)next();
            current_size += len;
        }
        }
    }
}

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec + 1e-9 * (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    double seconds = 20.0;
    uint64_t seed = (uint64_t)time(NULL);
    const char *save = ".";
    int first_dir = argc;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--seconds") == 0 && i + 1 < argc)
            seconds = atof(argv[++i]);
        else if (strcmp(argv[i], "--seed") == 0 && i + 1 < argc)
            seed = strtoull(argv[++i], NULL, 10);
        else if (strcmp(argv[i], "--save") == 0 && i + 1 < argc)
            save = argv[++i];
        else {
            first_dir = i;
            break;
        }
    }
    if (first_dir >= argc) {
        fprintf(stderr, "usage: fuzz_driver [--seconds S] [--seed N] [--save DIR] CORPUS_DIR...\n");
        return 2;
    }
    signal(SIGABRT, on_crash);
    signal(SIGSEGV, on_crash);
    signal(SIGBUS, on_crash);
    signal(SIGFPE, on_crash);
    double t0 = now();
    for (int i = first_dir; i < argc; i++) load_dir(argv[i]);
    if (!corpus_n) {
        fprintf(stderr, "fuzz_driver: empty corpus\n");
        return 2;
    }
    printf("fuzz_driver: replayed %zu corpus inputs in %.2f s; mutating for %.0f s, seed %llu\n",
           corpus_n, now() - t0, seconds, (unsigned long long)seed);
    fflush(stdout);
    state = seed;
    unsigned long long runs = 0;
    double t1 = now();
    while (now() - t1 < seconds) {
        mutate();
        snprintf(crash_path, sizeof crash_path, "%s/crash-%llu-%llu", save,
                 (unsigned long long)seed, runs);
        run_current();
        runs++;
        /* keep a few mutants as new starting points */
        if (corpus_n < 4096 && next() % 64 == 0) add_entry(current, current_size);
    }
    printf("fuzz_driver: %llu mutated inputs in %.1f s (%.0f/s), no finding\n", runs, now() - t1,
           runs / (now() - t1));
    return 0;
}
