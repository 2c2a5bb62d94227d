/*
 * The GLSL backend's GL thread and headless EGL set-up.
 *
 * All GL work of a context runs on one thread that the library starts, so a
 * search works whatever is current on the caller's thread (ParaView's GUI
 * has a GLX context current there, and eglMakeCurrent on that thread fails
 * with EGL_BAD_ACCESS). The thread:
 *   1. enumerates EGL devices (EGL_EXT_device_enumeration) and picks one:
 *      SPHNB_EGL_DEVICE (an index, or "software" for Mesa's llvmpipe) over
 *      sphnb_config.glsl_device (an index, -1 = prefer hardware); devices
 *      whose extensions name EGL_MESA_device_software are software;
 *   2. gets a display for it (EGL_PLATFORM_DEVICE_EXT; the surfaceless Mesa
 *      platform when no device can be enumerated), a core-profile 4.3
 *      context falling back to 3.3, made current without a surface;
 *   3. initialises GLEW (Debian's GLEW is built for GLX: glewInit returns 4,
 *      GLEW_ERROR_NO_GLX_DISPLAY, after the GL part succeeded, so 3 and 4
 *      count as success and GLEW_VERSION_3_3 decides);
 *   4. builds the programs (glsl_passes.c), then runs jobs until stopped.
 *
 * Process exit. Libraries are finalised in an order the library does not
 * choose: ParaView destroys its filters from destructors that run after
 * libEGL (libglvnd) has freed its own state in _dl_fini, and an EGL call
 * then writes into freed memory. So every live worker is listed, and an exit
 * hook (atexit, registered when the first worker starts, hence run by exit()
 * before _dl_fini finalises any library) stops them all while EGL is still
 * whole. A worker stopped by the hook is "retired": later jobs fail with a
 * message, and stopping it frees host memory only, never calls EGL. A child
 * made by fork() has none of the parent's threads: its workers are retired
 * the same way at the fork, so nothing waits for a thread that does not
 * exist there.
 */
#include "glsl_internal.h"

#include <EGL/egl.h>
#include <EGL/eglext.h>
#include <GL/glew.h>

#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#define MAX_DEVICES 32

struct sphnb_gl_worker {
    pthread_t thread;
    pthread_mutex_t lock;
    pthread_cond_t wake, done;
    void (*fn)(void *);
    void *arg;
    int pending, stop;
    /* start-up */
    int device;
    int started, start_failed;
    char message[SPHNB_ERROR_CAPACITY];
    /* The process-wide list of live workers (registry_lock). `retired`: the
     * thread is gone (stopped by the exit hook, or not copied by fork) and
     * nothing may call EGL for this worker again. `hook_busy`: the exit hook
     * is stopping it right now; its owner waits for that before freeing. */
    struct sphnb_gl_worker *next_live;
    int listed, retired, hook_busy;
    /* owned by the thread */
    EGLDisplay display;
    EGLContext context;
    sphnb_gl_state *state;
    int software;
    int max_texture;
    char description[256];
};

/* ---- EGL entry points ---- */

typedef struct egl_api {
    PFNEGLQUERYDEVICESEXTPROC query_devices;
    PFNEGLQUERYDEVICESTRINGEXTPROC query_device_string;
    PFNEGLGETPLATFORMDISPLAYEXTPROC get_platform_display;
} egl_api;

static void load_egl(egl_api *api)
{
    api->query_devices = (PFNEGLQUERYDEVICESEXTPROC)eglGetProcAddress("eglQueryDevicesEXT");
    api->query_device_string =
        (PFNEGLQUERYDEVICESTRINGEXTPROC)eglGetProcAddress("eglQueryDeviceStringEXT");
    api->get_platform_display =
        (PFNEGLGETPLATFORMDISPLAYEXTPROC)eglGetProcAddress("eglGetPlatformDisplayEXT");
}

static int list_devices(const egl_api *api, EGLDeviceEXT *devices, int *software)
{
    EGLint count = 0;
    if (!api->query_devices || !api->query_device_string) return 0;
    if (!api->query_devices(MAX_DEVICES, devices, &count) || count < 0) return 0;
    for (EGLint i = 0; i < count; i++) {
        const char *ext = api->query_device_string(devices[i], EGL_EXTENSIONS);
        software[i] = ext && strstr(ext, "EGL_MESA_device_software") != NULL;
    }
    return (int)count;
}

/* SPHNB_EGL_DEVICE: -2 unset, -1 "software", >= 0 an index, -3 invalid. */
static int env_device(const char **text)
{
    const char *v = getenv("SPHNB_EGL_DEVICE");
    *text = v;
    if (!v || !*v) return -2;
    if (strcmp(v, "software") == 0) return -1;
    char *end = NULL;
    long k = strtol(v, &end, 10);
    if (*end != '\0' || k < 0 || k >= MAX_DEVICES) return -3;
    return (int)k;
}

/* ---- probe for AUTO ---- */

static pthread_once_t probe_once = PTHREAD_ONCE_INIT;
static int probe_result;

static void run_probe(void)
{
    egl_api api;
    load_egl(&api);
    EGLDeviceEXT devices[MAX_DEVICES];
    int software[MAX_DEVICES];
    int count = list_devices(&api, devices, software);
    const char *text;
    int forced = env_device(&text);
    probe_result = 0;
    if (forced == -1) {
        for (int i = 0; i < count; i++)
            if (software[i]) probe_result = 1;
        return;
    }
    if (forced >= 0) {
        if (forced < count) probe_result = software[forced] ? 1 : 2;
        return;
    }
    for (int i = 0; i < count; i++) {
        int kind = software[i] ? 1 : 2;
        if (kind > probe_result) probe_result = kind;
    }
}

int sphnb__gl_probe(void)
{
    pthread_once(&probe_once, run_probe);
    return probe_result;
}

/* ---- context creation on the GL thread ---- */

static pthread_mutex_t glew_lock = PTHREAD_MUTEX_INITIALIZER;

static int try_display(sphnb_gl_worker *w, EGLDisplay display, char *why, size_t why_size)
{
    EGLint major = 0, minor = 0;
    w->software = 0;
    if (display == EGL_NO_DISPLAY || !eglInitialize(display, &major, &minor)) {
        snprintf(why, why_size, "eglInitialize failed (0x%x)", (unsigned)eglGetError());
        return 0;
    }
    if (!eglBindAPI(EGL_OPENGL_API)) {
        snprintf(why, why_size, "eglBindAPI(EGL_OPENGL_API) failed (0x%x)",
                 (unsigned)eglGetError());
        return 0;
    }
    const EGLint config_attribs[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_SURFACE_TYPE,
                                     EGL_PBUFFER_BIT, EGL_NONE};
    EGLConfig config = NULL;
    EGLint configs = 0;
    if (!eglChooseConfig(display, config_attribs, &config, 1, &configs) || configs < 1) {
        const EGLint any[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
        if (!eglChooseConfig(display, any, &config, 1, &configs) || configs < 1) {
            snprintf(why, why_size, "no EGL config for desktop OpenGL");
            return 0;
        }
    }
    static const int versions[2][2] = {{4, 3}, {3, 3}};
    EGLContext context = EGL_NO_CONTEXT;
    int version = 0;
    for (int v = 0; v < 2 && context == EGL_NO_CONTEXT; v++) {
        const EGLint attribs[] = {EGL_CONTEXT_MAJOR_VERSION, versions[v][0],
                                  EGL_CONTEXT_MINOR_VERSION, versions[v][1],
                                  EGL_CONTEXT_OPENGL_PROFILE_MASK,
                                  EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT, EGL_NONE};
        context = eglCreateContext(display, config, EGL_NO_CONTEXT, attribs);
        version = versions[v][0] * 10 + versions[v][1];
    }
    if (context == EGL_NO_CONTEXT) {
        snprintf(why, why_size, "no OpenGL 4.3 or 3.3 core context (0x%x)",
                 (unsigned)eglGetError());
        return 0;
    }
    if (!eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, context)) {
        snprintf(why, why_size, "eglMakeCurrent without a surface failed (0x%x)",
                 (unsigned)eglGetError());
        eglDestroyContext(display, context);
        return 0;
    }
    pthread_mutex_lock(&glew_lock);
    GLenum glew = glewInit();
    int glew_ok = (glew == GLEW_OK || glew == 3 || glew == 4) && GLEW_VERSION_3_3;
    pthread_mutex_unlock(&glew_lock);
    if (!glew_ok) {
        snprintf(why, why_size, "GLEW could not load OpenGL 3.3 (glewInit returned %u)",
                 (unsigned)glew);
        eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
        eglDestroyContext(display, context);
        return 0;
    }
    const char *renderer = (const char *)glGetString(GL_RENDERER);
    const char *gl_version = (const char *)glGetString(GL_VERSION);
    if (renderer && (strstr(renderer, "llvmpipe") || strstr(renderer, "softpipe") ||
                     strstr(renderer, "SWR")))
        w->software = 1;
    GLint max_texture = 0;
    glGetIntegerv(GL_MAX_TEXTURE_SIZE, &max_texture);
    GLint attachments = 0, draw_buffers = 0;
    glGetIntegerv(GL_MAX_COLOR_ATTACHMENTS, &attachments);
    glGetIntegerv(GL_MAX_DRAW_BUFFERS, &draw_buffers);
    if (attachments < 8 || draw_buffers < 8) {
        snprintf(why, why_size, "the GL context has %d colour attachments, 8 are needed",
                 attachments < draw_buffers ? attachments : draw_buffers);
        eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
        eglDestroyContext(display, context);
        return 0;
    }
    w->max_texture = max_texture > 16384 ? 16384 : max_texture;
    snprintf(w->description, sizeof w->description, "%s, OpenGL %s",
             renderer ? renderer : "unknown renderer", gl_version ? gl_version : "?");
    w->state = sphnb__gl_state_create(version >= 43 ? "#version 430 core\n"
                                                    : "#version 330 core\n",
                                      why, why_size);
    if (!w->state) {
        eglMakeCurrent(display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
        eglDestroyContext(display, context);
        return 0;
    }
    w->display = display;
    w->context = context;
    return 1;
}

static int create_context(sphnb_gl_worker *w)
{
    egl_api api;
    load_egl(&api);
    EGLDeviceEXT devices[MAX_DEVICES];
    int software[MAX_DEVICES];
    int count = list_devices(&api, devices, software);
    const char *env_text;
    int forced = env_device(&env_text);
    if (forced == -3) {
        snprintf(w->message, sizeof w->message,
                 "GLSL: SPHNB_EGL_DEVICE='%s' is neither a device index nor 'software'",
                 env_text);
        return 0;
    }
    int order[MAX_DEVICES], tries = 0;
    const char *what = "an EGL device";
    if (forced == -1) {
        what = "a software EGL device (SPHNB_EGL_DEVICE=software)";
        for (int i = 0; i < count; i++)
            if (software[i]) order[tries++] = i;
    } else if (forced >= 0 || w->device >= 0) {
        int k = forced >= 0 ? forced : w->device;
        if (k >= count) {
            snprintf(w->message, sizeof w->message,
                     "GLSL: EGL device %d asked for (%s) but %d device%s found", k,
                     forced >= 0 ? "SPHNB_EGL_DEVICE" : "sphnb_config.glsl_device", count,
                     count == 1 ? " was" : "s were");
            return 0;
        }
        order[tries++] = k;
    } else {
        for (int pass = 0; pass < 2; pass++) /* hardware first */
            for (int i = 0; i < count; i++)
                if (software[i] == pass) order[tries++] = i;
    }
    char why[200] = "";
    for (int t = 0; t < tries; t++) {
        EGLDisplay d = api.get_platform_display
                           ? api.get_platform_display(EGL_PLATFORM_DEVICE_EXT,
                                                      devices[order[t]], NULL)
                           : EGL_NO_DISPLAY;
        if (try_display(w, d, why, sizeof why)) {
            if (software[order[t]]) w->software = 1;
            return 1;
        }
    }
    if (count == 0 && forced == -2 && w->device < 0 && api.get_platform_display) {
        /* No device enumeration: Mesa's surfaceless platform. */
        EGLDisplay d = api.get_platform_display(EGL_PLATFORM_SURFACELESS_MESA,
                                                EGL_DEFAULT_DISPLAY, NULL);
        if (d != EGL_NO_DISPLAY && try_display(w, d, why, sizeof why)) return 1;
    }
    if (tries == 0)
        snprintf(w->message, sizeof w->message,
                 "GLSL: no EGL display could be initialised: %s (%d EGL device%s; is an EGL "
                 "vendor library such as Mesa's libEGL_mesa or NVIDIA's installed?)",
                 count == 0 ? "no EGL device found" : "no such device", count,
                 count == 1 ? "" : "s");
    else
        snprintf(w->message, sizeof w->message,
                 "GLSL: no EGL display could be initialised on %s (%s; %d tried)", what, why,
                 tries);
    return 0;
}

/* ---- the thread ---- */

static void *worker_main(void *arg)
{
    sphnb_gl_worker *w = arg;
    int ok = create_context(w);
    pthread_mutex_lock(&w->lock);
    w->started = 1;
    w->start_failed = !ok;
    pthread_cond_broadcast(&w->done);
    pthread_mutex_unlock(&w->lock);
    if (!ok) {
        eglReleaseThread();
        return NULL;
    }
    for (;;) {
        pthread_mutex_lock(&w->lock);
        while (!w->pending && !w->stop) pthread_cond_wait(&w->wake, &w->lock);
        if (w->stop && !w->pending) {
            pthread_mutex_unlock(&w->lock);
            break;
        }
        void (*fn)(void *) = w->fn;
        void *fn_arg = w->arg;
        pthread_mutex_unlock(&w->lock);
        fn(fn_arg);
        pthread_mutex_lock(&w->lock);
        w->pending = 0;
        pthread_cond_broadcast(&w->done);
        pthread_mutex_unlock(&w->lock);
    }
    sphnb__gl_state_destroy(w->state);
    eglMakeCurrent(w->display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    eglDestroyContext(w->display, w->context);
    /* The display is left initialised: other contexts of this process may
     * share it, and eglTerminate would pull it from under them. */
    eglReleaseThread();
    return NULL;
}

/* ---- the registry of live workers and the exit hook ---- */

static pthread_mutex_t registry_lock = PTHREAD_MUTEX_INITIALIZER;
static pthread_cond_t registry_changed = PTHREAD_COND_INITIALIZER;
static sphnb_gl_worker *live_workers;
/* 1 once exit() ran the hook; 2 in a child of fork(). No worker starts then. */
static int workers_closed;
static pthread_once_t hooks_once = PTHREAD_ONCE_INIT;
static int hooks_installed;

static void unlink_worker(sphnb_gl_worker *w)
{
    for (sphnb_gl_worker **p = &live_workers; *p; p = &(*p)->next_live)
        if (*p == w) {
            *p = w->next_live;
            break;
        }
    w->next_live = NULL;
    w->listed = 0;
}

/* Asks the thread to finish and waits for it; it releases its GL objects
 * and EGL context on the way out. */
static void join_worker(sphnb_gl_worker *w)
{
    pthread_mutex_lock(&w->lock);
    w->stop = 1;
    pthread_cond_signal(&w->wake);
    pthread_mutex_unlock(&w->lock);
    pthread_join(w->thread, NULL);
}

/* exit(): stop every live worker while libEGL and the driver are intact. */
static void stop_workers_at_exit(void)
{
    pthread_mutex_lock(&registry_lock);
    workers_closed = 1;
    for (;;) {
        sphnb_gl_worker *w = live_workers;
        if (!w) break;
        unlink_worker(w);
        w->hook_busy = 1;
        pthread_mutex_unlock(&registry_lock);
        /* exit() called from inside a GL job cannot wait for its own thread:
         * leave that worker to the process's end. */
        if (!pthread_equal(pthread_self(), w->thread)) join_worker(w);
        pthread_mutex_lock(&registry_lock);
        w->hook_busy = 0;
        w->retired = 1;
        pthread_cond_broadcast(&registry_changed);
    }
    pthread_mutex_unlock(&registry_lock);
}

/* fork(): hold the registry across it, so the child sees a consistent list. */
static void fork_prepare(void) { pthread_mutex_lock(&registry_lock); }
static void fork_parent(void) { pthread_mutex_unlock(&registry_lock); }
static void fork_child(void)
{
    /* Only the forking thread exists in the child: no GL thread answers a
     * job there, and the workers' own locks may have been held at the fork.
     * Retire them without touching those locks. */
    for (sphnb_gl_worker *w = live_workers; w; w = w->next_live) {
        w->retired = 1;
        w->listed = 0;
    }
    live_workers = NULL;
    workers_closed = 2;
    pthread_mutex_init(&registry_lock, NULL);
    pthread_cond_init(&registry_changed, NULL);
}

static void install_hooks(void)
{
    hooks_installed = atexit(stop_workers_at_exit) == 0 &&
                      pthread_atfork(fork_prepare, fork_parent, fork_child) == 0;
}

static const char *closed_message(int closed)
{
    return closed == 2 ? "GLSL: this process is a child of fork(); its GL thread stayed in the "
                         "parent (create the context after the fork)"
                       : "GLSL: the process is exiting; the GL thread has been stopped";
}

/* ---- the worker's life ---- */

static void free_worker(sphnb_gl_worker *w, int destroy_locks)
{
    if (destroy_locks) {
        pthread_mutex_destroy(&w->lock);
        pthread_cond_destroy(&w->wake);
        pthread_cond_destroy(&w->done);
    }
    free(w);
}

sphnb_status sphnb__gl_worker_start(int device, sphnb_gl_worker **out, char *message,
                                    size_t message_size)
{
    *out = NULL;
    pthread_once(&hooks_once, install_hooks);
    if (!hooks_installed) {
        snprintf(message, message_size,
                 "GLSL: could not register the exit hook that stops the GL thread before "
                 "libEGL is finalised");
        return SPHNB_ERR_BACKEND_UNAVAILABLE;
    }
    sphnb_gl_worker *w = calloc(1, sizeof *w);
    if (!w) {
        snprintf(message, message_size, "GLSL: out of memory starting the GL thread");
        return SPHNB_ERR_OUT_OF_MEMORY;
    }
    w->device = device;
    pthread_mutex_init(&w->lock, NULL);
    pthread_cond_init(&w->wake, NULL);
    pthread_cond_init(&w->done, NULL);
    /* Listed before the thread starts, so an exit() racing with this start
     * still finds and stops it. */
    pthread_mutex_lock(&registry_lock);
    int closed = workers_closed;
    if (!closed) {
        w->next_live = live_workers;
        live_workers = w;
        w->listed = 1;
    }
    pthread_mutex_unlock(&registry_lock);
    if (closed) {
        snprintf(message, message_size, "%s", closed_message(closed));
        free_worker(w, 1);
        return SPHNB_ERR_BACKEND_UNAVAILABLE;
    }
    if (pthread_create(&w->thread, NULL, worker_main, w) != 0) {
        snprintf(message, message_size, "GLSL: could not start the GL thread");
        pthread_mutex_lock(&registry_lock);
        unlink_worker(w);
        pthread_mutex_unlock(&registry_lock);
        free_worker(w, 1);
        return SPHNB_ERR_BACKEND_UNAVAILABLE;
    }
    pthread_mutex_lock(&w->lock);
    while (!w->started) pthread_cond_wait(&w->done, &w->lock);
    pthread_mutex_unlock(&w->lock);
    if (w->start_failed) {
        snprintf(message, message_size, "%s", w->message);
        sphnb__gl_worker_stop(w); /* the thread has ended: this only joins it */
        return SPHNB_ERR_BACKEND_UNAVAILABLE;
    }
    *out = w;
    return SPHNB_OK;
}

int sphnb__gl_worker_run(sphnb_gl_worker *w, void (*fn)(void *arg), void *arg,
                         char *message, size_t message_size)
{
    pthread_mutex_lock(&registry_lock);
    int usable = w->listed;
    int closed = workers_closed;
    pthread_mutex_unlock(&registry_lock);
    if (!usable) {
        snprintf(message, message_size, "%s", closed_message(closed ? closed : 1));
        return 0;
    }
    pthread_mutex_lock(&w->lock);
    if (w->stop) { /* the exit hook got here first */
        pthread_mutex_unlock(&w->lock);
        snprintf(message, message_size, "%s", closed_message(1));
        return 0;
    }
    w->fn = fn;
    w->arg = arg;
    w->pending = 1;
    pthread_cond_signal(&w->wake);
    while (w->pending) pthread_cond_wait(&w->done, &w->lock);
    pthread_mutex_unlock(&w->lock);
    return 1;
}

void sphnb__gl_worker_stop(sphnb_gl_worker *w)
{
    if (!w) return;
    pthread_mutex_lock(&registry_lock);
    while (w->hook_busy) pthread_cond_wait(&registry_changed, &registry_lock);
    int owner_joins = w->listed;
    if (owner_joins) unlink_worker(w);
    int forked = workers_closed == 2;
    pthread_mutex_unlock(&registry_lock);
    if (owner_joins) join_worker(w);
    /* Retired by the exit hook: the thread is joined and its EGL objects are
     * released, so only host memory is left. In a forked child the locks may
     * be in any state: leave them. */
    free_worker(w, !(forked && !owner_joins));
}

sphnb_gl_state *sphnb__gl_worker_state(sphnb_gl_worker *w) { return w->state; }
const char *sphnb__gl_worker_description(const sphnb_gl_worker *w) { return w->description; }
int sphnb__gl_worker_is_software(const sphnb_gl_worker *w) { return w->software; }
int sphnb__gl_worker_max_texture(const sphnb_gl_worker *w) { return w->max_texture; }
