/* compute.c - what the compute options share (csrc/compute.h): the GL 4.3
 * check, the entry points, the programs (#version 430 core, one file, the
 * stage chosen by SP_STAGE) and the per-pixel key buffers. */
#include "compute.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

sp_result sp__compute_require(sp_context *ctx, const char *option)
{
    if (ctx->info.compute) return SP_OK;
    return sp__fail(SP_ERR_LIMIT,
                    "%s: needs GL 4.3 compute shaders with storage buffers and image stores; this %s context "
                    "is GL %d.%d (driver: %s): use the default point passes",
                    option, ctx->backend->name, ctx->info.gl_version_number / 10, ctx->info.gl_version_number % 10,
                    ctx->info.gl_version);
}

sp_result sp__cs_program(sp_context *ctx, const char *file, int stage, const char *defines, GLuint *out)
{
    char head[1024];
    snprintf(head, sizeof head, "#define SP_STAGE %d\n#define SP_LOCAL_X %d\n#define SP_LOCAL_Y 1\n%s", stage,
             SP_CS_GROUP_1D, defines ? defines : "");
    GLuint sh = 0;
    sp_result r = sp__shader_compile(ctx, GL_COMPUTE_SHADER, "#version 430 core\n", file, head, &sh);
    if (r != SP_OK) {
        char msg[4096];
        snprintf(msg, sizeof msg, "%s", sp_last_error());
        return sp__fail(r, "SP_STAGE %d: %s", stage, msg);
    }
    sp_gl *gl = &ctx->gl;
    GLuint p = gl->CreateProgram();
    gl->AttachShader(p, sh);
    gl->DeleteShader(sh);    /* flagged: deleted with the program */
    char what[160];
    snprintf(what, sizeof what, "compute shader %s (SP_STAGE %d)", file, stage);
    SP_TRY(sp__program_link(ctx, p, what));
    ctx->counts.programs++;
    *out = p;
    return SP_OK;
}

sp_result sp__cs_load(sp_context *ctx, sp__cs_gl *gl, const char *file)
{
#define SP__CS_LOAD(name)                                                                   \
    *(void **)&gl->name = ctx->backend->get_proc(ctx, "gl" #name);                           \
    if (!gl->name) return sp__fail(SP_ERR_LIMIT, "%s: GL function gl%s not found", file, #name);
    SP__CS_LOAD(DispatchCompute)
    SP__CS_LOAD(MemoryBarrier)
    SP__CS_LOAD(BindBufferBase)
    SP__CS_LOAD(BindImageTexture)
    SP__CS_LOAD(Uniform2i)
    SP__CS_LOAD(Uniform1ui)
    SP__CS_LOAD(ClearTexImage)
    SP__CS_LOAD(TexBuffer)
    SP__CS_LOAD(ClearBufferData)
    SP__CS_LOAD(DispatchComputeIndirect)
    SP__CS_LOAD(ClearBufferSubData)
#undef SP__CS_LOAD
    return SP_OK;
}

sp_result sp__cs_create(sp_context *ctx, const char *file, const char *defines, sp__cs *cs)
{
    memset(cs, 0, sizeof *cs);
    cs->ctx = ctx;
    SP_TRY(sp__cs_load(ctx, &cs->gl, file));
    sp_result r = SP_OK;
    for (int k = 0; k < 3 && r == SP_OK; ++k) r = sp__cs_program(ctx, file, k, defines, &cs->stage[k]);
    if (r != SP_OK) {
        char msg[4096];
        snprintf(msg, sizeof msg, "%s", sp_last_error());
        sp__cs_release(cs);
        return sp__fail(r, "%s", msg);
    }
    return sp__gl_check(ctx, file);
}

void sp__cs_release(sp__cs *cs)
{
    if (!cs->ctx || sp__bind(cs->ctx) != SP_OK) return;
    sp_gl *gl = &cs->ctx->gl;
    for (int k = 0; k < 3; ++k)
        if (cs->stage[k]) {
            gl->DeleteProgram(cs->stage[k]);
            cs->ctx->counts.programs--;
            cs->stage[k] = 0;
        }
    if (cs->buffers[0]) {
        gl->DeleteBuffers(2, cs->buffers);
        cs->ctx->counts.buffers -= 2;
        cs->buffers[0] = cs->buffers[1] = 0;
    }
    cs->pixels = 0;
}

sp_result sp__cs_keys(sp__cs *cs, int pixels)
{
    if (cs->pixels >= pixels) return SP_OK;
    sp_gl *gl = &cs->ctx->gl;
    if (!cs->buffers[0]) {
        gl->GenBuffers(2, cs->buffers);
        cs->ctx->counts.buffers += 2;
    }
    uint32_t *fill = malloc((size_t)pixels * sizeof *fill);
    if (!fill) return sp__fail(SP_ERR_OUT_OF_MEMORY, "compute key buffers of %d pixels: out of memory", pixels);
    memset(fill, 0xff, (size_t)pixels * sizeof *fill);
    for (int k = 0; k < 2; ++k) {
        gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, cs->buffers[k]);
        gl->BufferData(GL_SHADER_STORAGE_BUFFER, (GLsizeiptr)pixels * 4, fill, GL_DYNAMIC_COPY);
    }
    gl->BindBuffer(GL_SHADER_STORAGE_BUFFER, 0);
    free(fill);
    cs->pixels = pixels;
    return sp__gl_check(cs->ctx, "compute key buffers");
}

GLenum sp__cs_format(int format)
{
    return format == SP_FORMAT_RGBA16F ? GL_RGBA16F : format == SP_FORMAT_RGBA8 ? GL_RGBA8 : GL_RGBA32F;
}

sp_result sp__cs_prepare(sp__cs *cs, sp_texture *target, const float clear[4])
{
    cs->t_prepare = sp__now_ms();
    SP_TRY(sp__cs_keys(cs, target->width * target->height));
    /* the pixels no particle wins keep the clear (a fast fill; stage 2 writes only the won pixels) */
    /* glClearTexImage (GL 4.4, in every context llvmpipe gives): a clear
     * through the framebuffer followed by a dispatch left most of a fresh
     * texture unwritten on llvmpipe (Mesa 22.3), even with glFinish between */
    cs->gl.ClearTexImage(target->id, 0, GL_RGBA, GL_FLOAT, clear);
    return sp__gl_check(cs->ctx, "compute target clear");
}

void sp__cs_unbind(sp__cs *cs, GLenum format, int buffers, int units, int first_buffer_unit)
{
    sp_gl *gl = &cs->ctx->gl;
    cs->gl.BindImageTexture(0, 0, 0, GL_FALSE, 0, GL_WRITE_ONLY, format);
    for (int k = 0; k < buffers; ++k) cs->gl.BindBufferBase(GL_SHADER_STORAGE_BUFFER, (GLuint)k, 0);
    for (int u = 0; u < units; ++u) {
        gl->ActiveTexture(GL_TEXTURE0 + (GLenum)u);
        gl->BindTexture(u < first_buffer_unit ? GL_TEXTURE_2D : GL_TEXTURE_BUFFER, 0);
    }
    gl->ActiveTexture(GL_TEXTURE0);
}

void sp__cs_set_int2(sp__cs *cs, GLuint p, const char *name, int x, int y)
{
    cs->ctx->gl.UseProgram(p);
    GLint loc = cs->ctx->gl.GetUniformLocation(p, name);
    if (loc >= 0) cs->gl.Uniform2i(loc, x, y);
}

void sp__cs_set_int(sp__cs *cs, GLuint p, const char *name, int v)
{
    cs->ctx->gl.UseProgram(p);
    GLint loc = cs->ctx->gl.GetUniformLocation(p, name);
    if (loc >= 0) cs->ctx->gl.Uniform1i(loc, v);
}

void sp__cs_set_float(sp__cs *cs, GLuint p, const char *name, int n, const float *v)
{
    sp_gl *gl = &cs->ctx->gl;
    gl->UseProgram(p);
    GLint loc = gl->GetUniformLocation(p, name);
    if (loc < 0) return;
    if (n == 1) gl->Uniform1fv(loc, 1, v);
    else if (n == 2) gl->Uniform2fv(loc, 1, v);
    else if (n == 3) gl->Uniform3fv(loc, 1, v);
    else gl->Uniform4fv(loc, 1, v);
}

void sp__cs_set_mat4(sp__cs *cs, GLuint p, const char *name, const float *m)
{
    cs->ctx->gl.UseProgram(p);
    GLint loc = cs->ctx->gl.GetUniformLocation(p, name);
    if (loc >= 0) cs->ctx->gl.UniformMatrix4fv(loc, 1, GL_FALSE, m);
}

void sp__cs_set_texture(sp__cs *cs, GLuint p, const char *name, int unit, const sp_texture *t)
{
    sp_gl *gl = &cs->ctx->gl;
    gl->UseProgram(p);
    GLint loc = gl->GetUniformLocation(p, name);
    if (loc < 0) return;
    gl->Uniform1i(loc, unit);
    gl->ActiveTexture(GL_TEXTURE0 + unit);
    gl->BindTexture(GL_TEXTURE_2D, t ? t->id : 0);
    gl->ActiveTexture(GL_TEXTURE0);
}
