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

sphnb_status sphnb__gl_worker_start(int device, sphnb_gl_worker **out, char *message,
                                    size_t message_size)
{
    *out = NULL;
    sphnb_gl_worker *w = calloc(1, sizeof *w);
    if (!w) {
        snprintf(message, message_size, "GLSL: out of memory starting the GL thread");
        return SPHNB_ERR_OUT_OF_MEMORY;
    }
    w->device = device;
    pthread_mutex_init(&w->lock, NULL);
    pthread_cond_init(&w->wake, NULL);
    pthread_cond_init(&w->done, NULL);
    if (pthread_create(&w->thread, NULL, worker_main, w) != 0) {
        snprintf(message, message_size, "GLSL: could not start the GL thread");
        pthread_mutex_destroy(&w->lock);
        pthread_cond_destroy(&w->wake);
        pthread_cond_destroy(&w->done);
        free(w);
        return SPHNB_ERR_BACKEND_UNAVAILABLE;
    }
    pthread_mutex_lock(&w->lock);
    while (!w->started) pthread_cond_wait(&w->done, &w->lock);
    pthread_mutex_unlock(&w->lock);
    if (w->start_failed) {
        pthread_join(w->thread, NULL);
        snprintf(message, message_size, "%s", w->message);
        pthread_mutex_destroy(&w->lock);
        pthread_cond_destroy(&w->wake);
        pthread_cond_destroy(&w->done);
        free(w);
        return SPHNB_ERR_BACKEND_UNAVAILABLE;
    }
    *out = w;
    return SPHNB_OK;
}

void sphnb__gl_worker_run(sphnb_gl_worker *w, void (*fn)(void *arg), void *arg)
{
    pthread_mutex_lock(&w->lock);
    w->fn = fn;
    w->arg = arg;
    w->pending = 1;
    pthread_cond_signal(&w->wake);
    while (w->pending) pthread_cond_wait(&w->done, &w->lock);
    pthread_mutex_unlock(&w->lock);
}

void sphnb__gl_worker_stop(sphnb_gl_worker *w)
{
    if (!w) return;
    pthread_mutex_lock(&w->lock);
    w->stop = 1;
    pthread_cond_signal(&w->wake);
    pthread_mutex_unlock(&w->lock);
    pthread_join(w->thread, NULL);
    pthread_mutex_destroy(&w->lock);
    pthread_cond_destroy(&w->wake);
    pthread_cond_destroy(&w->done);
    free(w);
}

sphnb_gl_state *sphnb__gl_worker_state(sphnb_gl_worker *w) { return w->state; }
const char *sphnb__gl_worker_description(const sphnb_gl_worker *w) { return w->description; }
int sphnb__gl_worker_is_software(const sphnb_gl_worker *w) { return w->software; }
int sphnb__gl_worker_max_texture(const sphnb_gl_worker *w) { return w->max_texture; }
