/*
 * Process-exit paths of a GLSL context (issue 12): run as
 *   test_exit_paths MODULE LATE MODE
 * where MODULE and LATE are the paths of exit_module's and exit_late's shared
 * libraries, loaded in that order (so LATE comes after libEGL and is
 * finalised after it, as ParaView's libraries are), and MODE one of
 *   alive            search, then exit(0) with the context never destroyed;
 *   atexit-before    destroy from an atexit handler registered before the
 *                    context existed (it runs after the library's exit hook);
 *   atexit-after     the same, registered after the search (it runs first);
 *   late-destructor  destroy from the destructor of a library loaded before
 *                    libEGL, so run after libEGL's (ParaView's order), after
 *                    checking that a search and a create fail there;
 *   late-destroy     the same destructor, destroying only (what ParaView's
 *                    filter destructor does);
 *   other-thread     create and search on one thread, destroy on another;
 *   fork             a child of fork() searches on the parent's context.
 * Prints "exit-paths: skipped: ..." and exits 0 without an EGL display.
 * A check that fails prints why and ends the process with a non-zero status;
 * the driver (exit_paths.py) also fails on a hang or a crash.
 */
#define _POSIX_C_SOURCE 200809L
#include <dlfcn.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>
#include <unistd.h>

#include "exit_late.h"
#include "exit_module.h"

static exit_module_search_fn module_search;
static exit_module_search_again_fn module_search_again;
static exit_module_create_glsl_fn module_create_glsl;
static exit_module_destroy_fn module_destroy;
static void (*late_adopt)(exit_late_fn fn, void *arg);
static exit_context *alive_ctx;

/* For checks made while the process exits: stdio may be gone. */
static void say(const char *text)
{
    if (write(STDOUT_FILENO, text, strlen(text)) < 0) _exit(3);
}

static void fail_now(const char *what, const char *why)
{
    say("exit-paths: FAILED: ");
    say(what);
    say(": ");
    say(why);
    say("\n");
    _exit(4);
}

static void load_modules(const char *path, const char *late_path)
{
    void *lib = dlopen(path, RTLD_NOW | RTLD_LOCAL);
    if (!lib) fail_now("dlopen", dlerror());
    void *late = dlopen(late_path, RTLD_NOW | RTLD_LOCAL);
    if (!late) fail_now("dlopen", dlerror());
    *(void **)&late_adopt = dlsym(late, "exit_late_adopt");
    *(void **)&module_search = dlsym(lib, "exit_module_search");
    *(void **)&module_search_again = dlsym(lib, "exit_module_search_again");
    *(void **)&module_create_glsl = dlsym(lib, "exit_module_create_glsl");
    *(void **)&module_destroy = dlsym(lib, "exit_module_destroy");
    if (!module_search || !module_search_again || !module_create_glsl || !module_destroy ||
        !late_adopt)
        fail_now("dlsym", "exit_module's functions are missing");
}

static exit_context *searched_context(void)
{
    char why[512] = "";
    exit_context *ctx = NULL;
    int st = module_search(&ctx, why, sizeof why);
    if (st == EXIT_MODULE_NO_GLSL) {
        printf("exit-paths: skipped: no EGL display (%s)\n", why);
        exit(0);
    }
    if (st != EXIT_MODULE_OK) fail_now("search", why);
    fflush(stdout);
    return ctx;
}

/* After the library's exit hook a search and a new GLSL context fail with
 * a message, and destroying frees host memory only. */
static void destroy_after_hook(void *arg)
{
    char why[512] = "";
    if (module_search_again(arg, why, sizeof why) == EXIT_MODULE_OK)
        fail_now("search after the exit hook", "it ran; the GL thread should be stopped");
    if (!strstr(why, "exiting")) fail_now("search after the exit hook: message", why);
    say("after the hook, search: ");
    say(why);
    say("\n");
    if (module_create_glsl(why, sizeof why) == EXIT_MODULE_OK)
        fail_now("a GLSL context created after the exit hook", "it started");
    if (!strstr(why, "exiting")) fail_now("create after the exit hook: message", why);
    module_destroy(arg);
    say("destroyed after the exit hook\n");
}

static void destroy_before_hook(void *arg)
{
    char why[512] = "";
    if (module_search_again(arg, why, sizeof why) != EXIT_MODULE_OK)
        fail_now("search in an atexit handler that runs before the hook", why);
    module_destroy(arg);
    say("destroyed before the exit hook\n");
}

static void destroy_only(void *arg)
{
    module_destroy(arg);
    say("destroyed in the late destructor\n");
}

static void at_exit_before(void) { destroy_after_hook(alive_ctx); }
static void at_exit_after(void) { destroy_before_hook(alive_ctx); }

static void *search_on_thread(void *arg)
{
    (void)arg;
    alive_ctx = searched_context();
    return NULL;
}

static void *destroy_on_thread(void *arg)
{
    module_destroy(arg);
    return NULL;
}

static int other_thread(void)
{
    pthread_t t;
    if (pthread_create(&t, NULL, search_on_thread, NULL) != 0) fail_now("thread", "create");
    pthread_join(t, NULL);
    module_destroy(alive_ctx); /* created on t, destroyed here */
    exit_context *ctx = searched_context();
    if (pthread_create(&t, NULL, destroy_on_thread, ctx) != 0) fail_now("thread", "create");
    pthread_join(t, NULL);
    printf("destroyed on other threads\n");
    return 0;
}

static int forked(void)
{
    exit_context *ctx = searched_context();
    pid_t child = fork();
    if (child < 0) fail_now("fork", "failed");
    char why[512] = "";
    if (child == 0) {
        if (module_search_again(ctx, why, sizeof why) == EXIT_MODULE_OK)
            fail_now("search in a forked child", "it ran on a GL thread the child lacks");
        if (!strstr(why, "fork")) fail_now("search in a forked child: message", why);
        module_destroy(ctx);
        printf("child: %s\n", why);
        fflush(stdout);
        _exit(0);
    }
    int status = 0;
    if (waitpid(child, &status, 0) != child || !WIFEXITED(status) || WEXITSTATUS(status) != 0)
        fail_now("forked child", "did not end with status 0");
    if (module_search_again(ctx, why, sizeof why) != EXIT_MODULE_OK)
        fail_now("search in the parent after fork", why);
    module_destroy(ctx);
    printf("parent searched after the fork\n");
    return 0;
}

int main(int argc, char **argv)
{
    if (argc != 4) {
        fprintf(stderr, "usage: %s MODULE LATE MODE\n", argv[0]);
        return 2;
    }
    const char *mode = argv[3];
    load_modules(argv[1], argv[2]);
    if (strcmp(mode, "alive") == 0) {
        alive_ctx = searched_context();
        exit(0);
    }
    if (strcmp(mode, "atexit-before") == 0) {
        if (atexit(at_exit_before) != 0) fail_now("atexit", "refused");
        alive_ctx = searched_context();
        exit(0);
    }
    if (strcmp(mode, "atexit-after") == 0) {
        alive_ctx = searched_context();
        if (atexit(at_exit_after) != 0) fail_now("atexit", "refused");
        exit(0);
    }
    if (strcmp(mode, "late-destructor") == 0) {
        alive_ctx = searched_context();
        late_adopt(destroy_after_hook, alive_ctx);
        exit(0);
    }
    if (strcmp(mode, "late-destroy") == 0) {
        alive_ctx = searched_context();
        late_adopt(destroy_only, alive_ctx);
        exit(0);
    }
    if (strcmp(mode, "other-thread") == 0) return other_thread();
    if (strcmp(mode, "fork") == 0) return forked();
    fprintf(stderr, "unknown mode '%s'\n", mode);
    return 2;
}
