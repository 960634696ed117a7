/* context.c - backend choice, GL 3.3 core context creation, the GL function
 * table and GL error reporting.
 *
 * Backend order for SP_BACKEND_AUTO: EGL first (the primary path: Mesa 25.1
 * removed OSMesa), then OSMesa. $SURFPART_BACKEND=egl|osmesa|auto overrides
 * an AUTO request. When nothing works, the message lists every backend tried
 * and why it failed. */
#include "gl.h"

#include <dlfcn.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <strings.h>

static _Thread_local sp_context *sp__current;

static void APIENTRY sp__debug_cb(GLenum source, GLenum type, GLuint id, GLenum severity,
                                  GLsizei length, const GLchar *message, const void *user)
{
    sp_context *ctx = (sp_context *)user;
    /* Compile errors arrive here too; the loader reports them with file
     * names from the info log instead. */
    if (type != GL_DEBUG_TYPE_ERROR || source == GL_DEBUG_SOURCE_SHADER_COMPILER || ctx->debug_error)
        return;
    ctx->debug_error = 1;
    snprintf(ctx->debug_message, sizeof ctx->debug_message, "%s", message);
}

sp_result sp__bind(sp_context *ctx)
{
    SP_CHECK_PTR(ctx);
    if (sp__current == ctx) return SP_OK;
    if (!ctx->backend->make_current(ctx))
        return sp__fail(SP_ERR_BACKEND_UNAVAILABLE, "%s: could not make the context current",
                        ctx->backend->name);
    sp__current = ctx;
    return SP_OK;
}

static const char *sp__gl_error_name(GLenum e)
{
    switch (e) {
    case GL_INVALID_ENUM: return "GL_INVALID_ENUM";
    case GL_INVALID_VALUE: return "GL_INVALID_VALUE";
    case GL_INVALID_OPERATION: return "GL_INVALID_OPERATION";
    case GL_INVALID_FRAMEBUFFER_OPERATION: return "GL_INVALID_FRAMEBUFFER_OPERATION";
    case GL_OUT_OF_MEMORY: return "GL_OUT_OF_MEMORY";
    default: return "GL error";
    }
}

sp_result sp__gl_check(sp_context *ctx, const char *where)
{
    GLenum e = ctx->gl.GetError();
    GLenum first = e;
    while (e != GL_NO_ERROR) e = ctx->gl.GetError(); /* drain */
    if (ctx->debug_error) {
        ctx->debug_error = 0;
        return sp__fail(SP_ERR_GL, "%s: %s (KHR_debug: %s)", where,
                        first != GL_NO_ERROR ? sp__gl_error_name(first) : "GL error",
                        ctx->debug_message);
    }
    if (first != GL_NO_ERROR)
        return sp__fail(SP_ERR_GL, "%s: %s (0x%04x)", where, sp__gl_error_name(first), first);
    return SP_OK;
}

sp_result sp_context_check(sp_context *ctx, const char *where)
{
    SP_TRY(sp__bind(ctx));
    return sp__gl_check(ctx, where ? where : "sp_context_check");
}

static int sp__load_gl(sp_context *ctx, char *why, size_t why_size)
{
#define SP__GL_LOAD(ret, name, args)                                                     \
    ctx->gl.name = (ret(APIENTRYP) args)ctx->backend->get_proc(ctx, "gl" #name);          \
    if (!ctx->gl.name) {                                                                 \
        snprintf(why, why_size, "GL function gl%s not found", #name);                    \
        return 0;                                                                        \
    }
    SP_GL_FUNCS(SP__GL_LOAD)
#undef SP__GL_LOAD
#define SP__GL_LOAD_OPT(ret, name, args)                                                 \
    ctx->gl.name = (ret(APIENTRYP) args)ctx->backend->get_proc(ctx, "gl" #name);
    SP_GL_FUNCS_OPTIONAL(SP__GL_LOAD_OPT)
#undef SP__GL_LOAD_OPT
    return 1;
}

static int sp__has_extension(sp_context *ctx, const char *ext)
{
    GLint n = 0;
    ctx->gl.GetIntegerv(GL_NUM_EXTENSIONS, &n);
    for (GLint i = 0; i < n; ++i) {
        const char *e = (const char *)ctx->gl.GetStringi(GL_EXTENSIONS, (GLuint)i);
        if (e && strcmp(e, ext) == 0) return 1;
    }
    return 0;
}

/* The glsl/ folder: desc, $SURFPART_GLSL_DIR, else ../glsl beside the folder
 * that holds this library (build/ or build-asan/). */
static void sp__find_glsl_dir(const char *requested, char *out, size_t size)
{
    const char *env = getenv("SURFPART_GLSL_DIR");
    if (requested && *requested) {
        snprintf(out, size, "%s", requested);
        return;
    }
    if (env && *env) {
        snprintf(out, size, "%s", env);
        return;
    }
    Dl_info info;
    if (dladdr((void *)&sp__find_glsl_dir, &info) && info.dli_fname) {
        char path[512];
        snprintf(path, sizeof path, "%s", info.dli_fname);
        char *slash = strrchr(path, '/');
        if (slash) {
            *slash = '\0';
            snprintf(out, size, "%s/../glsl", path);
            return;
        }
    }
    snprintf(out, size, "glsl");
}

static sp_result sp__finish_setup(sp_context *ctx)
{
    sp_gl *gl = &ctx->gl;
    const char *ver = (const char *)gl->GetString(GL_VERSION);
    GLint major = 0, minor = 0;
    gl->GetIntegerv(GL_MAJOR_VERSION, &major);
    gl->GetIntegerv(GL_MINOR_VERSION, &minor);
    if (major * 10 + minor < 33)
        return sp__fail(SP_ERR_BACKEND_UNAVAILABLE, "%s: GL %d.%d (%s) is below the 3.3 core required",
                        ctx->backend->name, major, minor, ver ? ver : "?");
    ctx->has_khr_debug = gl->DebugMessageCallback && sp__has_extension(ctx, "GL_KHR_debug");
    if (ctx->debug && ctx->has_khr_debug) {
        gl->Enable(GL_DEBUG_OUTPUT);
        gl->Enable(GL_DEBUG_OUTPUT_SYNCHRONOUS);
        gl->DebugMessageCallback(sp__debug_cb, ctx);
        gl->DebugMessageControl(GL_DONT_CARE, GL_DONT_CARE, GL_DONT_CARE, 0, NULL, GL_TRUE);
    }
    sp_context_info *in = &ctx->info;
    memset(in, 0, sizeof *in);
    in->backend = ctx->backend_id;
    in->debug = ctx->debug && ctx->has_khr_debug;
    gl->GetIntegerv(GL_MAX_TEXTURE_SIZE, &in->max_texture_size);
    gl->GetIntegerv(GL_MAX_DRAW_BUFFERS, &in->max_draw_buffers);
    GLfloat range[2] = {0, 0};
    gl->GetFloatv(GL_POINT_SIZE_RANGE, range);
    in->max_point_size = range[1];
    snprintf(in->platform, sizeof in->platform, "%s", ctx->platform);
    snprintf(in->gl_version, sizeof in->gl_version, "%s", ver ? ver : "");
    snprintf(in->gl_renderer, sizeof in->gl_renderer, "%s", (const char *)gl->GetString(GL_RENDERER));
    snprintf(in->gl_vendor, sizeof in->gl_vendor, "%s", (const char *)gl->GetString(GL_VENDOR));
    snprintf(in->glsl_version, sizeof in->glsl_version, "%s",
             (const char *)gl->GetString(GL_SHADING_LANGUAGE_VERSION));
    snprintf(in->glsl_dir, sizeof in->glsl_dir, "%s", ctx->glsl_dir);
    /* gallivm (llvmpipe, softpipe's JIT) ends every loop of an invocation
     * after LP_MAX_TGSI_LOOP_ITERATIONS = 65535 iterations in all, silently:
     * measured in tests/hard_cases/test_counts.py (F = 0.655 F_ref for a
     * bucket of 10^5 entries). */
    if (strstr(in->gl_renderer, "llvmpipe") || strstr(in->gl_renderer, "softpipe"))
        in->loop_budget = SP_GALLIVM_LOOP_LIMIT;
    /* What the compute options need (csrc/compute.c): GL 4.3 core; a 3.3
     * request caps it, whatever the driver returned. */
    in->gl_version_number = major * 10 + minor;
    if (ctx->req_version == 33 && in->gl_version_number > 33) in->gl_version_number = 33;
    in->compute = in->gl_version_number >= 43;
    in->int64_atomics = in->compute && sp__has_extension(ctx, "GL_ARB_gpu_shader_int64") &&
                        sp__has_extension(ctx, "GL_NV_shader_atomic_int64");

    gl->GenVertexArrays(1, &ctx->vao);
    gl->BindVertexArray(ctx->vao);
    /* Shader Model 3.0 has no gl_VertexID: the fullscreen pass reads its
     * corners from a vertex buffer (one triangle over the target: (-1,-1),
     * (3,-1), (-1,3)), points their index from a float attribute (draw.c). */
    static const float corners[6] = {-1.0f, -1.0f, 3.0f, -1.0f, -1.0f, 3.0f};
    gl->GenBuffers(1, &ctx->corner_vbo);
    gl->BindBuffer(GL_ARRAY_BUFFER, ctx->corner_vbo);
    gl->BufferData(GL_ARRAY_BUFFER, sizeof corners, corners, GL_STATIC_DRAW);
    gl->VertexAttribPointer(SP_ATTRIB_CORNER, 2, GL_FLOAT, GL_FALSE, 0, NULL);
    gl->GenBuffers(1, &ctx->index_vbo);
    gl->BindBuffer(GL_ARRAY_BUFFER, 0);
    gl->GenFramebuffers(1, &ctx->fbo);
    gl->Enable(GL_PROGRAM_POINT_SIZE);
    /* Legacy-faithful: no sRGB, no dithering in float targets. */
    gl->Disable(GL_DITHER);
    return sp__gl_check(ctx, "context setup");
}

int sp__gl_versions_to_try(int req, int out[SP_GL_VERSION_TRIES])
{
    static const int all[SP_GL_VERSION_TRIES] = {46, 45, 44, 43, 33};
    if (req != 0) {
        out[0] = req;
        return 1;
    }
    memcpy(out, all, sizeof all);
    return SP_GL_VERSION_TRIES;
}

static int sp__parse_backend_env(int *out)
{
    const char *env = getenv("SURFPART_BACKEND");
    if (!env || !*env) return 1;
    if (!strcasecmp(env, "auto")) *out = SP_BACKEND_AUTO;
    else if (!strcasecmp(env, "egl")) *out = SP_BACKEND_EGL;
    else if (!strcasecmp(env, "osmesa")) *out = SP_BACKEND_OSMESA;
    else return 0;
    return 1;
}

sp_result sp_context_create(const sp_context_desc *desc, sp_context **out)
{
    SP_CHECK_PTR(out);
    *out = NULL;
    sp_context_desc d = {0};
    if (desc) d = *desc;
    if (d.backend < SP_BACKEND_AUTO || d.backend > SP_BACKEND_OSMESA)
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "backend = %d: must be 0 (auto), 1 (egl) or 2 (osmesa)", d.backend);
    if (d.gl_version != 0 && d.gl_version != 33 && !(d.gl_version >= 43 && d.gl_version <= 46))
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "gl_version = %d: must be 0 (the highest), 33, 43, 44, 45 or 46", d.gl_version);
    if (d.backend == SP_BACKEND_AUTO && !sp__parse_backend_env(&d.backend))
        return sp__fail(SP_ERR_INVALID_ARGUMENT,
                        "SURFPART_BACKEND = '%s': must be one of egl, osmesa, auto",
                        getenv("SURFPART_BACKEND"));

    const sp__backend *order[2];
    int ids[2], n = 0;
    if (d.backend == SP_BACKEND_AUTO || d.backend == SP_BACKEND_EGL) {
        order[n] = &sp__backend_egl;
        ids[n++] = SP_BACKEND_EGL;
    }
    if (d.backend == SP_BACKEND_AUTO || d.backend == SP_BACKEND_OSMESA) {
        order[n] = &sp__backend_osmesa;
        ids[n++] = SP_BACKEND_OSMESA;
    }

    char tried[1536] = "";
    for (int i = 0; i < n; ++i) {
        sp_context *ctx = calloc(1, sizeof *ctx);
        if (!ctx) return sp__fail(SP_ERR_OUT_OF_MEMORY, "sp_context_create: out of memory");
        ctx->backend = order[i];
        ctx->backend_id = ids[i];
        ctx->debug = d.debug != 0;
        ctx->req_version = d.gl_version;
        sp__find_glsl_dir(d.glsl_dir, ctx->glsl_dir, sizeof ctx->glsl_dir);
        char why[512] = "";
        int ok = order[i]->create(ctx, ctx->debug, why, sizeof why);
        if (ok) {
            sp__current = NULL;
            if (sp__bind(ctx) != SP_OK) {
                snprintf(why, sizeof why, "make-current failed");
                ok = 0;
            } else if (!sp__load_gl(ctx, why, sizeof why)) {
                ok = 0;
            } else if (sp__finish_setup(ctx) != SP_OK) {
                snprintf(why, sizeof why, "%s", sp_last_error());
                ok = 0;
            }
            if (!ok) {
                order[i]->destroy(ctx);
                sp__current = NULL;
            }
        }
        if (ok) {
            sp_clear_error();
            *out = ctx;
            return SP_OK;
        }
        free(ctx);
        size_t len = strlen(tried);
        snprintf(tried + len, sizeof tried - len, "%s%s: %s", len ? "; " : "", order[i]->name, why);
    }
    return sp__fail(SP_ERR_BACKEND_UNAVAILABLE, "no GL 3.3+ core context could be created (tried %s)",
                    tried);
}

void sp_context_destroy(sp_context *ctx)
{
    if (!ctx) return;
    if (sp__bind(ctx) == SP_OK) {
        if (ctx->depth_rb) ctx->gl.DeleteRenderbuffers(1, &ctx->depth_rb);
        if (ctx->fbo) ctx->gl.DeleteFramebuffers(1, &ctx->fbo);
        if (ctx->vao) ctx->gl.DeleteVertexArrays(1, &ctx->vao);
        if (ctx->corner_vbo) ctx->gl.DeleteBuffers(1, &ctx->corner_vbo);
        if (ctx->index_vbo) ctx->gl.DeleteBuffers(1, &ctx->index_vbo);
        if (ctx->timer_query) ctx->gl.DeleteQueries(1, &ctx->timer_query);
        if (ctx->debug && ctx->has_khr_debug) ctx->gl.DebugMessageCallback(NULL, NULL);
        ctx->gl.Finish();
    }
    ctx->backend->destroy(ctx);
    if (sp__current == ctx) sp__current = NULL;
    free(ctx->records);
    free(ctx);
}

sp_result sp_context_get_info(sp_context *ctx, sp_context_info *out)
{
    SP_CHECK_PTR(ctx);
    SP_CHECK_PTR(out);
    *out = ctx->info;
    return SP_OK;
}

sp_result sp_context_get_object_counts(sp_context *ctx, sp_object_counts *out)
{
    SP_CHECK_PTR(ctx);
    SP_CHECK_PTR(out);
    *out = ctx->counts;
    return SP_OK;
}

sp_result sp_context_finish(sp_context *ctx)
{
    SP_TRY(sp__bind(ctx));
    ctx->gl.Finish();
    return sp__gl_check(ctx, "glFinish");
}
