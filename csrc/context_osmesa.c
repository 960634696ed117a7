/* context_osmesa.c - the OSMesa backend.
 *
 * NOTE: Mesa 25.1 removed OSMesa. EGL (context_egl.c) is the primary path;
 * this backend serves older Mesa (Debian 12 ships 22.3 with libosmesa6) as a
 * second, independent software path. libOSMesa is opened at run time, so a
 * machine without it still runs EGL, and its absence is an error message,
 * not a link failure. The constants below are those of GL/osmesa.h, copied
 * so that building needs no OSMesa header. */
#include "gl.h"

#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>

#define SP_OSMESA_FORMAT 0x22
#define SP_OSMESA_DEPTH_BITS 0x30
#define SP_OSMESA_STENCIL_BITS 0x31
#define SP_OSMESA_ACCUM_BITS 0x32
#define SP_OSMESA_PROFILE 0x33
#define SP_OSMESA_CORE_PROFILE 0x34
#define SP_OSMESA_CONTEXT_MAJOR_VERSION 0x36
#define SP_OSMESA_CONTEXT_MINOR_VERSION 0x37

typedef void *sp__OSMesaContext;
typedef sp__OSMesaContext (*sp__PFNCREATEATTRIBS)(const int *attribs, sp__OSMesaContext share);
typedef unsigned char (*sp__PFNMAKECURRENT)(sp__OSMesaContext c, void *buf, unsigned type, int w, int h);
typedef void (*sp__PFNDESTROY)(sp__OSMesaContext c);
typedef void *(*sp__PFNGETPROC)(const char *name);

static struct {
    void *handle;
    sp__PFNCREATEATTRIBS CreateContextAttribs;
    sp__PFNMAKECURRENT MakeCurrent;
    sp__PFNDESTROY DestroyContext;
    sp__PFNGETPROC GetProcAddress;
} sp__os;

typedef struct sp__os_ctx {
    sp__OSMesaContext ctx;
    unsigned char buffer[4 * 4 * 4]; /* the 4x4 default framebuffer, never drawn to */
} sp__os_ctx;

static int sp__os_load(char *why, size_t n)
{
    if (sp__os.handle) return 1;
    const char *names[] = {"libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so"};
    void *h = NULL;
    for (size_t i = 0; i < sizeof names / sizeof *names && !h; ++i)
        h = dlopen(names[i], RTLD_NOW | RTLD_LOCAL);
    if (!h) {
        snprintf(why, n, "libOSMesa.so.8 not found (install libosmesa6; Mesa >= 25.1 has no OSMesa)");
        return 0;
    }
    sp__os.CreateContextAttribs = (sp__PFNCREATEATTRIBS)dlsym(h, "OSMesaCreateContextAttribs");
    sp__os.MakeCurrent = (sp__PFNMAKECURRENT)dlsym(h, "OSMesaMakeCurrent");
    sp__os.DestroyContext = (sp__PFNDESTROY)dlsym(h, "OSMesaDestroyContext");
    sp__os.GetProcAddress = (sp__PFNGETPROC)dlsym(h, "OSMesaGetProcAddress");
    if (!sp__os.CreateContextAttribs || !sp__os.MakeCurrent || !sp__os.DestroyContext ||
        !sp__os.GetProcAddress) {
        snprintf(why, n, "libOSMesa lacks OSMesaCreateContextAttribs (needs Mesa >= 11.2)");
        return 0;
    }
    sp__os.handle = h;
    return 1;
}

static int sp__os_create(sp_context *ctx, int debug, char *why, size_t n)
{
    if (!sp__os_load(why, n)) return 0;
    /* as context_egl.c: the highest core version, or the one asked for */
    sp__OSMesaContext c = NULL;
    int vers[SP_GL_VERSION_TRIES];
    int nv = sp__gl_versions_to_try(ctx->req_version, vers);
    for (int i = 0; i < nv && !c; ++i) {
        const int attr[] = {SP_OSMESA_FORMAT, GL_RGBA,
                            SP_OSMESA_DEPTH_BITS, 24,
                            SP_OSMESA_STENCIL_BITS, 0,
                            SP_OSMESA_ACCUM_BITS, 0,
                            SP_OSMESA_PROFILE, SP_OSMESA_CORE_PROFILE,
                            SP_OSMESA_CONTEXT_MAJOR_VERSION, vers[i] / 10,
                            SP_OSMESA_CONTEXT_MINOR_VERSION, vers[i] % 10,
                            0};
        c = sp__os.CreateContextAttribs(attr, NULL);
    }
    if (!c) {
        snprintf(why, n, "OSMesaCreateContextAttribs(GL %d.%d core) failed", vers[nv - 1] / 10, vers[nv - 1] % 10);
        return 0;
    }
    sp__os_ctx *o = calloc(1, sizeof *o);
    if (!o) {
        sp__os.DestroyContext(c);
        snprintf(why, n, "out of memory");
        return 0;
    }
    o->ctx = c;
    ctx->backend_data = o;
    snprintf(ctx->platform, sizeof ctx->platform, "osmesa");
    (void)debug; /* OSMesa has no debug-context flag; KHR_debug still works */
    return 1;
}

static int sp__os_make_current(sp_context *ctx)
{
    sp__os_ctx *o = ctx->backend_data;
    return sp__os.MakeCurrent(o->ctx, o->buffer, GL_UNSIGNED_BYTE, 4, 4) != 0;
}

static void *sp__os_get_proc(sp_context *ctx, const char *name) { return sp__os.GetProcAddress(name); }

static void sp__os_destroy(sp_context *ctx)
{
    sp__os_ctx *o = ctx->backend_data;
    if (!o) return;
    sp__os.DestroyContext(o->ctx);
    free(o);
    ctx->backend_data = NULL;
}

const sp__backend sp__backend_osmesa = {"osmesa", sp__os_create, sp__os_make_current, sp__os_get_proc,
                                        sp__os_destroy};
