/* context_egl.c - the EGL backend, the primary one.
 *
 * libEGL is opened with dlopen, so the library links no GL implementation.
 * Platform order: the EGL device platform (EGL_EXT_platform_device) with a
 * hardware device where one exists, else Mesa's surfaceless platform
 * (EGL_MESA_platform_surfaceless, llvmpipe on machines without a GPU).
 * $SURFPART_EGL_PLATFORM=device|surfaceless forces one. No window surface is
 * ever made: every pass renders into framebuffer objects, so the context is
 * made current with EGL_NO_SURFACE (EGL_KHR_surfaceless_context).
 *
 * An EGLDisplay is shared by every context of its platform in the process,
 * and eglTerminate would destroy all of them: displays are counted here and
 * never terminated (see sp__display_unref). libEGL itself is never
 * dlclose'd (Mesa's drivers do not support being unloaded). */
#include "gl.h"

#define EGL_EGL_PROTOTYPES 0
#include <EGL/egl.h>
#include <EGL/eglext.h>

#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#ifndef EGL_PLATFORM_SURFACELESS_MESA
#define EGL_PLATFORM_SURFACELESS_MESA 0x31DD
#endif

typedef struct sp__egl_api {
    void *handle;
    PFNEGLGETPROCADDRESSPROC GetProcAddress;
    PFNEGLQUERYSTRINGPROC QueryString;
    PFNEGLINITIALIZEPROC Initialize;
    PFNEGLTERMINATEPROC Terminate;
    PFNEGLBINDAPIPROC BindAPI;
    PFNEGLCHOOSECONFIGPROC ChooseConfig;
    PFNEGLCREATECONTEXTPROC CreateContext;
    PFNEGLDESTROYCONTEXTPROC DestroyContext;
    PFNEGLMAKECURRENTPROC MakeCurrent;
    PFNEGLGETERRORPROC GetError;
    PFNEGLGETPLATFORMDISPLAYEXTPROC GetPlatformDisplayEXT;
    PFNEGLQUERYDEVICESEXTPROC QueryDevicesEXT;
    PFNEGLQUERYDEVICESTRINGEXTPROC QueryDeviceStringEXT;
} sp__egl_api;

static sp__egl_api sp__egl;

typedef struct sp__egl_display {
    EGLDisplay dpy;
    int refs;
} sp__egl_display;

#define SP__EGL_MAX_DISPLAYS 8
static sp__egl_display sp__displays[SP__EGL_MAX_DISPLAYS];

typedef struct sp__egl_ctx {
    EGLDisplay dpy;
    EGLContext ctx;
} sp__egl_ctx;

static int sp__egl_load(char *why, size_t n)
{
    if (sp__egl.handle) return 1;
    const char *names[] = {"libEGL.so.1", "libEGL.so"};
    void *h = NULL;
    for (size_t i = 0; i < sizeof names / sizeof *names && !h; ++i)
        h = dlopen(names[i], RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        snprintf(why, n, "libEGL.so.1 not found (%s); install libegl1 and libegl-mesa0", dlerror());
        return 0;
    }
    sp__egl.GetProcAddress = (PFNEGLGETPROCADDRESSPROC)dlsym(h, "eglGetProcAddress");
    if (!sp__egl.GetProcAddress) {
        snprintf(why, n, "libEGL has no eglGetProcAddress");
        return 0;
    }
#define SP__EGL_SYM(field, name)                                                        \
    sp__egl.field = (void *)sp__egl.GetProcAddress(name);                              \
    if (!sp__egl.field) sp__egl.field = dlsym(h, name);                                \
    if (!sp__egl.field) {                                                              \
        snprintf(why, n, "libEGL lacks %s", name);                                     \
        return 0;                                                                      \
    }
    SP__EGL_SYM(QueryString, "eglQueryString")
    SP__EGL_SYM(Initialize, "eglInitialize")
    SP__EGL_SYM(Terminate, "eglTerminate")
    SP__EGL_SYM(BindAPI, "eglBindAPI")
    SP__EGL_SYM(ChooseConfig, "eglChooseConfig")
    SP__EGL_SYM(CreateContext, "eglCreateContext")
    SP__EGL_SYM(DestroyContext, "eglDestroyContext")
    SP__EGL_SYM(MakeCurrent, "eglMakeCurrent")
    SP__EGL_SYM(GetError, "eglGetError")
    SP__EGL_SYM(GetPlatformDisplayEXT, "eglGetPlatformDisplayEXT")
#undef SP__EGL_SYM
    sp__egl.QueryDevicesEXT = (PFNEGLQUERYDEVICESEXTPROC)sp__egl.GetProcAddress("eglQueryDevicesEXT");
    sp__egl.QueryDeviceStringEXT =
        (PFNEGLQUERYDEVICESTRINGEXTPROC)sp__egl.GetProcAddress("eglQueryDeviceStringEXT");
    sp__egl.handle = h;
    return 1;
}

static int sp__has_word(const char *list, const char *word)
{
    if (!list) return 0;
    size_t n = strlen(word);
    for (const char *p = list; (p = strstr(p, word)); p += n)
        if ((p == list || p[-1] == ' ') && (p[n] == ' ' || p[n] == '\0')) return 1;
    return 0;
}

static int sp__display_ref(EGLDisplay dpy, int delta)
{
    for (int i = 0; i < SP__EGL_MAX_DISPLAYS; ++i)
        if (sp__displays[i].dpy == dpy) return sp__displays[i].refs += delta;
    if (delta <= 0) return 0;
    for (int i = 0; i < SP__EGL_MAX_DISPLAYS; ++i)
        if (!sp__displays[i].dpy) {
            sp__displays[i].dpy = dpy;
            return sp__displays[i].refs = delta;
        }
    return 1; /* table full: never terminate this display */
}

/* The last context of a display going does not terminate it: eglTerminate
 * makes Mesa unload its driver, and a driver loaded and unloaded a thousand
 * times (create/destroy cycles) is slower and hides its allocations from
 * LeakSanitizer behind an unloaded module. An initialised display is
 * process state held by libEGL, reused by the next context. */
static void sp__display_unref(EGLDisplay dpy)
{
    for (int i = 0; i < SP__EGL_MAX_DISPLAYS; ++i)
        if (sp__displays[i].dpy == dpy && sp__displays[i].refs > 0) sp__displays[i].refs--;
}

/* A hardware device display, or EGL_NO_DISPLAY. */
static EGLDisplay sp__device_display(char *why, size_t n)
{
    const char *cext = sp__egl.QueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
    if (!sp__has_word(cext, "EGL_EXT_platform_device") || !sp__egl.QueryDevicesEXT) {
        snprintf(why, n, "no EGL_EXT_platform_device");
        return EGL_NO_DISPLAY;
    }
    EGLDeviceEXT devs[16];
    EGLint count = 0;
    if (!sp__egl.QueryDevicesEXT(16, devs, &count) || count == 0) {
        snprintf(why, n, "eglQueryDevicesEXT found no device");
        return EGL_NO_DISPLAY;
    }
    for (EGLint i = 0; i < count; ++i) {
        const char *ext =
            sp__egl.QueryDeviceStringEXT ? sp__egl.QueryDeviceStringEXT(devs[i], EGL_EXTENSIONS) : NULL;
        if (sp__has_word(ext, "EGL_MESA_device_software")) continue; /* llvmpipe: use surfaceless */
        EGLDisplay dpy = sp__egl.GetPlatformDisplayEXT(EGL_PLATFORM_DEVICE_EXT, devs[i], NULL);
        if (dpy != EGL_NO_DISPLAY) return dpy;
    }
    snprintf(why, n, "%d EGL device(s), none of them hardware", (int)count);
    return EGL_NO_DISPLAY;
}

static int sp__egl_create(sp_context *ctx, int debug, char *why, size_t n)
{
    if (!sp__egl_load(why, n)) return 0;
    const char *force = getenv("SURFPART_EGL_PLATFORM");
    char dev_why[256] = "not tried";
    EGLDisplay dpy = EGL_NO_DISPLAY;
    const char *platform = "egl-surfaceless";
    if (!force || !*force || !strcmp(force, "device")) {
        dpy = sp__device_display(dev_why, sizeof dev_why);
        if (dpy != EGL_NO_DISPLAY) platform = "egl-device";
    }
    if (dpy == EGL_NO_DISPLAY && (!force || !*force || !strcmp(force, "surfaceless"))) {
        const char *cext = sp__egl.QueryString(EGL_NO_DISPLAY, EGL_EXTENSIONS);
        if (!sp__has_word(cext, "EGL_MESA_platform_surfaceless")) {
            snprintf(why, n, "device platform: %s; surfaceless platform: EGL_MESA_platform_surfaceless missing",
                     dev_why);
            return 0;
        }
        dpy = sp__egl.GetPlatformDisplayEXT(EGL_PLATFORM_SURFACELESS_MESA, EGL_DEFAULT_DISPLAY, NULL);
    }
    if (dpy == EGL_NO_DISPLAY) {
        snprintf(why, n, "no EGL display (device platform: %s; SURFPART_EGL_PLATFORM=%s)", dev_why,
                 force ? force : "");
        return 0;
    }
    EGLint major = 0, minor = 0;
    if (!sp__egl.Initialize(dpy, &major, &minor)) {
        snprintf(why, n, "eglInitialize failed (0x%04x) on %s", sp__egl.GetError(), platform);
        return 0;
    }
    sp__display_ref(dpy, 1);
    const char *dext = sp__egl.QueryString(dpy, EGL_EXTENSIONS);
    if (!sp__has_word(dext, "EGL_KHR_surfaceless_context")) {
        snprintf(why, n, "%s: EGL_KHR_surfaceless_context missing", platform);
        sp__display_unref(dpy);
        return 0;
    }
    if (!sp__egl.BindAPI(EGL_OPENGL_API)) {
        snprintf(why, n, "%s: eglBindAPI(EGL_OPENGL_API) failed", platform);
        sp__display_unref(dpy);
        return 0;
    }
    EGLConfig config = (EGLConfig)0;
    if (!sp__has_word(dext, "EGL_KHR_no_config_context")) {
        const EGLint cattr[] = {EGL_RENDERABLE_TYPE, EGL_OPENGL_BIT, EGL_NONE};
        EGLint nc = 0;
        if (!sp__egl.ChooseConfig(dpy, cattr, &config, 1, &nc) || nc < 1) {
            snprintf(why, n, "%s: no EGL config with EGL_OPENGL_BIT", platform);
            sp__display_unref(dpy);
            return 0;
        }
    }
    /* The highest core version the backend gives (the compute options need
     * 4.3), or the one asked for; the faithful path's #version 330 core
     * shaders run unchanged in any of them. */
    EGLContext ec = EGL_NO_CONTEXT;
    int vers[SP_GL_VERSION_TRIES];
    int nv = sp__gl_versions_to_try(ctx->req_version, vers);
    for (int i = 0; i < nv && ec == EGL_NO_CONTEXT; ++i) {
        const EGLint attr[] = {EGL_CONTEXT_MAJOR_VERSION, vers[i] / 10,
                               EGL_CONTEXT_MINOR_VERSION, vers[i] % 10,
                               EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                               EGL_CONTEXT_OPENGL_DEBUG, debug ? EGL_TRUE : EGL_FALSE,
                               EGL_NONE};
        ec = sp__egl.CreateContext(dpy, config, EGL_NO_CONTEXT, attr);
    }
    if (ec == EGL_NO_CONTEXT) {
        snprintf(why, n, "%s: eglCreateContext(GL %d.%d core) failed (0x%04x)", platform,
                 vers[nv - 1] / 10, vers[nv - 1] % 10, sp__egl.GetError());
        sp__display_unref(dpy);
        return 0;
    }
    sp__egl_ctx *e = calloc(1, sizeof *e);
    if (!e) {
        sp__egl.DestroyContext(dpy, ec);
        sp__display_unref(dpy);
        snprintf(why, n, "out of memory");
        return 0;
    }
    e->dpy = dpy;
    e->ctx = ec;
    ctx->backend_data = e;
    snprintf(ctx->platform, sizeof ctx->platform, "%s", platform);
    return 1;
}

static int sp__egl_make_current(sp_context *ctx)
{
    sp__egl_ctx *e = ctx->backend_data;
    return sp__egl.MakeCurrent(e->dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, e->ctx) == EGL_TRUE;
}

static void *sp__egl_get_proc(sp_context *ctx, const char *name)
{
    return (void *)sp__egl.GetProcAddress(name);
}

static void sp__egl_destroy(sp_context *ctx)
{
    sp__egl_ctx *e = ctx->backend_data;
    if (!e) return;
    sp__egl.MakeCurrent(e->dpy, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT);
    sp__egl.DestroyContext(e->dpy, e->ctx);
    sp__display_unref(e->dpy);
    free(e);
    ctx->backend_data = NULL;
}

const sp__backend sp__backend_egl = {"egl", sp__egl_create, sp__egl_make_current, sp__egl_get_proc,
                                     sp__egl_destroy};
